"""Channels-last memory format for the network's convolutions."""

from __future__ import annotations

from typing import Optional

import torch
from torch import nn

_CONV_2D = (nn.Conv2d, nn.ConvTranspose2d)
_CONV_3D = (nn.Conv3d, nn.ConvTranspose3d)


def resolve_channels_last(value: Optional[bool], device: torch.device) -> bool:
    """
    Return whether to run the convolutions in channels-last memory.

    ``None`` (auto) chooses it on the CPU, where oneDNN's kernels prefer
    channels-last: faster (``dr-stereo-bench`` variants ``nocl`` and ``fp32+nocl``;
    docs/performance.md), with the same output to rounding (bundled weights on Motorcycle: bf16
    0.02 px disparity and 0.002 uncertainty at most, fp32 2e-5 px on average).
    CUDA keeps the contiguous layout.

    :param value: True or False to force, None for auto.
    :param device: the device the network runs on.
    """
    if value is not None:
        return bool(value)
    return device.type == 'cpu'


def to_channels_last(model: nn.Module) -> int:
    """
    Put every convolution's weights in channels-last memory, in place.

    2-D (transposed) convolutions get ``torch.channels_last`` and 3-D ones
    ``torch.channels_last_3d`` (``model.to(memory_format=...)`` cannot do both: each
    format exists for one rank). oneDNN then picks its channels-last kernels, the
    outputs come out channels-last and the layout follows the data from there. The
    values computed are the same up to the kernels' rounding.

    :param model: the network.
    :return: the number of modules converted.
    """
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
