"""Validation and conversion of numpy stereo images for the network."""

from __future__ import annotations

from typing import Tuple

import numpy as np
import torch
import torch.nn.functional as F


def validate_pair(left: np.ndarray, right: np.ndarray) -> None:
    """Raise ValueError unless both are non-empty, equal-shape (H, W[, 1 or 3]) uint8 arrays."""
    for name, img in (('left', left), ('right', right)):
        if not isinstance(img, np.ndarray):
            msg = f'{name} image must be a numpy array, got {type(img).__name__}'
            raise ValueError(msg)
        if img.size == 0:
            msg = f'{name} image is empty (shape {img.shape})'
            raise ValueError(msg)
        if img.dtype != np.uint8:
            msg = (f'{name} image has dtype {img.dtype}; expected uint8 (convert 16-bit '
                   'or float images to 8-bit first)')
            raise ValueError(msg)
        if not (img.ndim == 2 or (img.ndim == 3 and img.shape[2] in (1, 3))):
            msg = (f'{name} image has shape {img.shape}; expected (H, W), (H, W, 1) or '
                   '(H, W, 3)')
            raise ValueError(msg)
    if left.shape != right.shape:
        msg = f'left {left.shape} and right {right.shape} images differ in shape'
        raise ValueError(msg)


def to_network_tensor(image: np.ndarray, size: Tuple[int, int],
                      device: torch.device) -> torch.Tensor:
    """(H, W[, C]) uint8 -> (1, 3, h, w) float32 in [0, 255], resized to ``size``."""
    arr = image if image.ndim == 3 else image[..., None]
    if arr.shape[2] == 1:
        arr = np.repeat(arr, 3, axis=2)
    arr = np.ascontiguousarray(arr)
    if not arr.flags.writeable:  # e.g. a decoded message's buffer (torch warns on those)
        arr = arr.copy()
    tensor = torch.from_numpy(arr).to(device)
    tensor = tensor.permute(2, 0, 1).unsqueeze(0).float()
    if tuple(tensor.shape[-2:]) != tuple(size):
        tensor = F.interpolate(tensor, size, mode='bilinear', align_corners=False,
                               antialias=True)
    return tensor
