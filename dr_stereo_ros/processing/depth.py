"""Depth gating and point packing for the node's outputs (geometry: ``geometry.py``)."""

from __future__ import annotations

import numpy as np


def gate_by_uncertainty(depth: np.ndarray, uncertainty: np.ndarray,
                        threshold: float) -> np.ndarray:
    """Return a copy of ``depth``: NaN where uncertainty > ``threshold`` or non-finite."""
    if depth.shape != uncertainty.shape:
        msg = f'depth {depth.shape} and uncertainty {uncertainty.shape} differ in shape'
        raise ValueError(msg)
    with np.errstate(invalid='ignore'):
        keep = uncertainty <= threshold
    return np.where(keep, depth, np.float32(np.nan)).astype(np.float32)


def pack_rgb(rgb: np.ndarray) -> np.ndarray:
    """Pack (H, W, 3) uint8 RGB into PCL's float32 'rgb' field (0x00RRGGBB bits)."""
    rgb = rgb.astype(np.uint32)
    packed = (rgb[..., 0] << 16) | (rgb[..., 1] << 8) | rgb[..., 2]
    return packed.astype(np.uint32).view(np.float32)
