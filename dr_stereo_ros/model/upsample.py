"""Learned convex upsampling from 1/4 to full resolution."""

from __future__ import annotations

import torch
import torch.nn.functional as F


def convex_upsample(low: torch.Tensor, weights: torch.Tensor) -> torch.Tensor:
    """
    Upsample ``low`` (B, 1, h, w) by 4 with per-pixel convex weights.

    ``weights``: (B, 9, 4h, 4w) softmax weights over the edge-replicated 3x3 neighbourhood
    (else ValueError). Scale a disparity by 4 first.
    """
    b, _, h, w = low.shape
    if weights.shape[-2:] != (4 * h, 4 * w) or weights.shape[1] != 9:
        msg = f'weights {tuple(weights.shape)} do not match a 4x upsampling of {h}x{w}'
        raise ValueError(msg)
    padded = F.pad(low.float(), (1, 1, 1, 1), mode='replicate')
    patches = F.unfold(padded, 3).view(b, 9, h, w)
    patches = F.interpolate(patches, scale_factor=4, mode='nearest')
    return (patches * weights.float()).sum(dim=1, keepdim=True)
