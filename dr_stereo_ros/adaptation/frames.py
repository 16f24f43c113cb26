"""Frames as tensors: padding to the network's multiple of 32 and random crops."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Tuple

import numpy as np
import torch
import torch.nn.functional as F

#: The network takes sizes that are multiples of this.
MULTIPLE = 32


@dataclass(frozen=True)
class StereoFrame:
    """One rectified pair: (H, W, 3) uint8 RGB ``left``/``right``, its ``source`` and ``name``."""

    left: np.ndarray
    right: np.ndarray
    source: str
    name: str

    @property
    def size(self) -> Tuple[int, int]:
        """Return (height, width)."""
        return self.left.shape[0], self.left.shape[1]


def to_tensor(image: np.ndarray) -> torch.Tensor:
    """(H, W, 3) uint8 -> (1, 3, H, W) float32 in [0, 255]."""
    return torch.from_numpy(np.ascontiguousarray(image)).permute(2, 0, 1)[None].float()


def padded(image: torch.Tensor) -> torch.Tensor:
    """Edge-pad (B, C, H, W) right and bottom to multiples of :data:`MULTIPLE`."""
    height, width = image.shape[-2:]
    pad_h, pad_w = (-height) % MULTIPLE, (-width) % MULTIPLE
    if pad_h or pad_w:
        image = F.pad(image, (0, pad_w, 0, pad_h), mode='replicate')
    return image


def fit_crop(crop: Tuple[int, int], size: Tuple[int, int]) -> Tuple[int, int]:
    """Return ``crop`` shrunk to ``size`` in multiples of 32; ValueError under 32x32."""
    if crop[0] < MULTIPLE or crop[1] < MULTIPLE:
        msg = f'the crop must be at least {MULTIPLE}x{MULTIPLE}, got {crop[0]}x{crop[1]}'
        raise ValueError(msg)
    if size[0] < MULTIPLE or size[1] < MULTIPLE:
        msg = (f'frames of {size[1]}x{size[0]} are too small to adapt on (at least '
               f'{MULTIPLE}x{MULTIPLE})')
        raise ValueError(msg)
    return (min(crop[0], size[0]) // MULTIPLE * MULTIPLE,
            min(crop[1], size[1]) // MULTIPLE * MULTIPLE)


def crop_origin(rng: np.random.Generator, size: Tuple[int, int],
                crop: Tuple[int, int]) -> Tuple[int, int]:
    """Return a random top-left corner (y, x) of a ``crop`` inside ``size``."""
    return (int(rng.integers(0, size[0] - crop[0] + 1)),
            int(rng.integers(0, size[1] - crop[1] + 1)))
