"""Channels-last memory format for the network's convolutions."""

from __future__ import annotations

from typing import Optional

import torch
from torch import nn

_CONV_2D = (nn.Conv2d, nn.ConvTranspose2d)
_CONV_3D = (nn.Conv3d, nn.ConvTranspose3d)


def resolve_channels_last(value: Optional[bool], device: torch.device) -> bool:
    """Return ``value``, or for None (auto) whether ``device`` is the CPU."""
    if value is not None:
        return bool(value)
    return device.type == 'cpu'


def to_channels_last(model: nn.Module) -> int:
    """Put every 2-D and 3-D convolution in channels-last memory, in place; return how many."""
    converted = 0
    for module in model.modules():
        if isinstance(module, _CONV_2D):
            module.to(memory_format=torch.channels_last)
        elif isinstance(module, _CONV_3D):
            module.to(memory_format=torch.channels_last_3d)
        else:
            continue
        converted += 1
    return converted
