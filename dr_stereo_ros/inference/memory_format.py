"""Channels-last memory format for the network's 2-D convolutions."""

from __future__ import annotations

from typing import Optional

import torch
from torch import nn

_CONV_2D = (nn.Conv2d, nn.ConvTranspose2d)


def resolve_channels_last(value: Optional[bool], device: torch.device,
                          precision: str) -> bool:
    """
    Return whether to run the 2-D convolutions in channels-last memory.

    ``None`` (auto) chooses it for bf16 on the CPU, where oneDNN's bf16 kernels are
    channels-last and the network measured 10-15 % faster with it at identical
    output (``dr-stereo-bench``, README); fp32 on the CPU showed no gain, and CUDA is
    left to its defaults.

    :param value: True or False to force, None for auto.
    :param device: the device the network runs on.
    :param precision: the resolved precision ('fp32', 'bf16' or 'fp16').
    """
    if value is not None:
        return bool(value)
    return device.type == 'cpu' and precision == 'bf16'


def to_channels_last_2d(model: nn.Module) -> int:
    """
    Put the weights of every 2-D (transposed) convolution in channels-last, in place.

    ``model.to(memory_format=torch.channels_last)`` fails on the rank-5 weights of
    the 3-D convolutions, so only the 2-D modules are converted; their outputs then
    come out channels-last, and the layout follows the data from there.

    :param model: the network.
    :return: the number of modules converted.
    """
    converted = 0
    for module in model.modules():
        if isinstance(module, _CONV_2D):
            module.to(memory_format=torch.channels_last)
            converted += 1
    return converted
