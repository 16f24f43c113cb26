"""Device and numeric-precision selection."""

from __future__ import annotations

from dataclasses import dataclass
import enum
from functools import lru_cache
from pathlib import Path
import re
from typing import Iterable, Optional, Union

import torch


class Precision(str, enum.Enum):
    """Precisions a user can ask for; INT8 runs only on the OpenVINO backend."""

    AUTO = 'auto'
    FP32 = 'fp32'
    BF16 = 'bf16'
    FP16 = 'fp16'
    INT8 = 'int8'

    def __str__(self) -> str:
        """Return the value users type, e.g. 'bf16'."""
        return self.value

    @classmethod
    def parse(cls, value: Union[str, 'Precision'],
              allowed: Optional[Iterable['Precision']] = None) -> 'Precision':
        """Return the precision ``value`` names; ValueError if not in ``allowed`` (default all)."""
        choices = tuple(cls) if allowed is None else tuple(allowed)
        try:
            precision = cls(value)
        except ValueError:
            precision = None
        if precision not in choices:
            names = ', '.join(p.value for p in choices)
            msg = f'unknown precision {value!r}; choose one of {names}'
            raise ValueError(msg)
        return precision


#: The precisions the torch backend runs.
TORCH_PRECISIONS = (Precision.AUTO, Precision.FP32, Precision.BF16, Precision.FP16)
#: Their names (what command lines offer as choices).
PRECISIONS = tuple(p.value for p in TORCH_PRECISIONS)


class Device(str, enum.Enum):
    """The kinds of device a user can ask for: 'auto' (CUDA when present), 'cpu', 'cuda'."""

    AUTO = 'auto'
    CPU = 'cpu'
    CUDA = 'cuda'

    def __str__(self) -> str:
        """Return the value users type, e.g. 'cuda'."""
        return self.value


_DEVICE = re.compile(r'^(auto|cpu|cuda)(?::(\d+))?$')


@dataclass(frozen=True)
class DeviceChoice:
    """A requested device: its :class:`Device` kind and, for 'cuda:N', the index."""

    kind: Device = Device.AUTO
    index: Optional[int] = None

    @classmethod
    def parse(cls, value: Union[str, 'DeviceChoice']) -> 'DeviceChoice':
        """Return the choice of 'auto', 'cpu', 'cuda' or 'cuda:N'; ValueError otherwise."""
        if isinstance(value, DeviceChoice):
            return value
        match = _DEVICE.match(str(value).strip().lower())
        if match is None or (match.group(2) is not None and match.group(1) != 'cuda'):
            msg = f"unknown device {value!r}; use 'auto', 'cpu', 'cuda' or 'cuda:N'"
            raise ValueError(msg)
        index = match.group(2)
        return cls(Device(match.group(1)), None if index is None else int(index))

    def __str__(self) -> str:
        """Return the name users type, e.g. 'cuda:1'."""
        return self.kind.value if self.index is None else f'{self.kind.value}:{self.index}'


# CPU flags of the matrix units oneDNN uses for bf16 convolutions and matmuls.
_FAST_BF16_FLAGS = frozenset({'amx_bf16', 'avx512_bf16'})


def resolve_device(name: str) -> torch.device:
    """Return the device for 'auto' | 'cpu' | 'cuda' | 'cuda:N'; ValueError if unavailable."""
    choice = DeviceChoice.parse(name)
    if choice.kind is Device.AUTO:
        return torch.device('cuda' if torch.cuda.is_available() else 'cpu')
    device = torch.device(str(choice))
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
    Return 'fp32', 'bf16' or 'fp16' for ``name`` on ``device``.

    'auto': bf16 on CPUs with :func:`cpu_has_fast_bf16`, else fp32; on CUDA bf16 where
    native, else fp16.

    :raises ValueError: for an unknown name or fp16 on the CPU.
    """
    precision = Precision.parse(name, TORCH_PRECISIONS)
    if precision is Precision.AUTO:
        if device.type == 'cuda':
            return 'bf16' if cuda_has_native_bf16(device) else 'fp16'
        return 'bf16' if cpu_has_fast_bf16() else 'fp32'
    if precision is Precision.FP16 and device.type == 'cpu':
        msg = "precision 'fp16' is only supported on CUDA; use 'bf16' or 'fp32' on CPU"
        raise ValueError(msg)
    return precision.value


def cuda_has_native_bf16(device: torch.device) -> bool:
    """Return True when the CUDA ``device`` runs bf16 natively (not emulated)."""
    with torch.cuda.device(device):
        return torch.cuda.is_bf16_supported(including_emulation=False)


@lru_cache(maxsize=1)
def cpu_has_fast_bf16(cpuinfo: Path = Path('/proc/cpuinfo')) -> bool:
    """Return whether ``cpuinfo`` lists AMX-BF16 or AVX512-BF16 and oneDNN can run bf16."""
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
