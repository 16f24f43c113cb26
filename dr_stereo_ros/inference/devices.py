"""Device and numeric-precision selection."""

from __future__ import annotations

from functools import lru_cache
from pathlib import Path

import torch

PRECISIONS = ('auto', 'fp32', 'bf16', 'fp16')

# CPU flags of the matrix units oneDNN uses for bf16 convolutions and matmuls.
_FAST_BF16_FLAGS = frozenset({'amx_bf16', 'avx512_bf16'})


def resolve_device(name: str) -> torch.device:
    """
    Map 'auto' | 'cpu' | 'cuda' | 'cuda:N' to an available torch device.

    :param name: the requested device ('auto' is CUDA when available, else CPU).
    :return: the device.
    :raises ValueError: for an unknown name, CUDA requested where it is not
        available, or a CUDA index this host does not have (the message lists
        the valid choices).
    """
    if name == 'auto':
        return torch.device('cuda' if torch.cuda.is_available() else 'cpu')
    try:
        device = torch.device(name)
    except RuntimeError as exc:
        msg = f"unknown device {name!r}; use 'auto', 'cpu' or 'cuda[:N]'"
        raise ValueError(msg) from exc
    if device.type not in ('cpu', 'cuda'):
        msg = f'device type {device.type!r} is not supported; use cpu or cuda'
        raise ValueError(msg)
    if device.type == 'cuda':
        _check_cuda_device(name, device)
    return device


def _check_cuda_device(name: str, device: torch.device) -> None:
    if not torch.cuda.is_available():
        why = ('this PyTorch build has no CUDA support' if torch.version.cuda is None
               else 'no CUDA device or driver was found')
        msg = f"device {name!r} requested but CUDA is not available ({why}); use 'cpu' or 'auto'"
        raise ValueError(msg)
    count = torch.cuda.device_count()
    if device.index is not None and device.index >= count:
        valid = 'cuda:0' if count == 1 else f'cuda:0 .. cuda:{count - 1}'
        msg = (f'device {name!r} requested but this host has {count} visible CUDA '
               f"device{'s' if count != 1 else ''} ({valid}, after CUDA_VISIBLE_DEVICES); "
               "use one of them, 'cuda' or 'auto'")
        raise ValueError(msg)


def resolve_precision(name: str, device: torch.device) -> str:
    """
    Return 'fp32', 'bf16' or 'fp16' for the requested precision on ``device``.

    'auto' is bf16 on CPUs with bf16 matrix units (AMX or AVX512-BF16, see
    :func:`cpu_has_fast_bf16`) and fp32 on other CPUs; on CUDA it is bf16 where the
    device supports it, fp16 otherwise. fp16 on the CPU is refused: its kernels are
    slow and inaccurate there.
    """
    if name not in PRECISIONS:
        msg = f'unknown precision {name!r}; choose one of {PRECISIONS}'
        raise ValueError(msg)
    if name == 'auto':
        if device.type == 'cuda':
            return 'bf16' if cuda_has_native_bf16(device) else 'fp16'
        return 'bf16' if cpu_has_fast_bf16() else 'fp32'
    if name == 'fp16' and device.type == 'cpu':
        msg = "precision 'fp16' is only supported on CUDA; use 'bf16' or 'fp32' on CPU"
        raise ValueError(msg)
    return name


def cuda_has_native_bf16(device: torch.device) -> bool:
    """Return True when the CUDA ``device`` runs bf16 natively (not emulated)."""
    with torch.cuda.device(device):
        return torch.cuda.is_bf16_supported(including_emulation=False)


@lru_cache(maxsize=1)
def cpu_has_fast_bf16(cpuinfo: Path = Path('/proc/cpuinfo')) -> bool:
    """
    Return True when this CPU has bf16 matrix units (AMX-BF16 or AVX512-BF16).

    On such CPUs oneDNN runs bf16 convolutions in hardware and the whole network in
    bf16 is markedly faster than fp32 at unchanged accuracy (``dr-stereo-bench``). The
    flags are read from ``cpuinfo`` (Linux); elsewhere, or when PyTorch's oneDNN
    build cannot run bf16, the answer is False and 'auto' stays fp32.

    :param cpuinfo: the kernel's CPU description file.
    """
    if not torch.backends.mkldnn.is_available():
        return False
    try:
        text = cpuinfo.read_text(errors='replace')
    except OSError:
        return False
    for line in text.splitlines():
        if line.startswith('flags'):
            return bool(_FAST_BF16_FLAGS & set(line.partition(':')[2].split()))
    return False
