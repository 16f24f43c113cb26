"""Device and numeric-precision selection."""

from __future__ import annotations

import torch

PRECISIONS = ('auto', 'fp32', 'bf16', 'fp16')


def resolve_device(name: str) -> torch.device:
    """Map 'auto' | 'cpu' | 'cuda' | 'cuda:N' to an available torch device."""
    if name == 'auto':
        return torch.device('cuda' if torch.cuda.is_available() else 'cpu')
    try:
        device = torch.device(name)
    except RuntimeError as exc:
        msg = f"unknown device {name!r}; use 'auto', 'cpu' or 'cuda[:N]'"
        raise ValueError(msg) from exc
    if device.type == 'cuda' and not torch.cuda.is_available():
        msg = f"device {name!r} requested but CUDA is not available; use 'cpu' or 'auto'"
        raise ValueError(msg)
    if device.type not in ('cpu', 'cuda'):
        msg = f'device type {device.type!r} is not supported; use cpu or cuda'
        raise ValueError(msg)
    return device


def resolve_precision(name: str, device: torch.device) -> str:
    """
    Return 'fp32', 'bf16' or 'fp16' for the requested precision on ``device``.

    'auto' is fp32 on the CPU (the reference path) and bf16 on CUDA devices that
    support it (fp16 otherwise). fp16 on the CPU is refused: its autocast kernels are
    slow and inaccurate there.
    """
    if name not in PRECISIONS:
        msg = f'unknown precision {name!r}; choose one of {PRECISIONS}'
        raise ValueError(msg)
    if name == 'auto':
        if device.type == 'cuda':
            return 'bf16' if torch.cuda.is_bf16_supported() else 'fp16'
        return 'fp32'
    if name == 'fp16' and device.type == 'cpu':
        msg = "precision 'fp16' is only supported on CUDA; use 'bf16' or 'fp32' on CPU"
        raise ValueError(msg)
    return name
