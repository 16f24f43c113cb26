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
    """
    The numeric precisions a user can ask for (``precision`` parameter, ``--precision``).

    AUTO, FP32, BF16 and FP16 are torch's (:data:`TORCH_PRECISIONS`); INT8 runs only on
    the OpenVINO backend.
    """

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
        """
        Return the precision named ``value`` (the edge where strings become enums).

        :param value: e.g. 'bf16'.
        :param allowed: the precisions valid here (default: all).
        :raises ValueError: for another value, listing the valid ones.
        """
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
    """
    A requested device: its kind and, for CUDA, an optional index.

    :ivar kind: :class:`Device`.
    :ivar index: the CUDA device index ('cuda:N'), or None.
    """

    kind: Device = Device.AUTO
    index: Optional[int] = None

    @classmethod
    def parse(cls, value: Union[str, 'DeviceChoice']) -> 'DeviceChoice':
        """
        Return the choice of 'auto', 'cpu', 'cuda' or 'cuda:N'.

        :raises ValueError: for anything else, saying what is valid.
        """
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
    """
    Map 'auto' | 'cpu' | 'cuda' | 'cuda:N' to an available torch device.

    :param name: the requested device ('auto' is CUDA when available, else CPU).
    :return: the device.
    :raises ValueError: for an unknown name, CUDA requested where it is not
        available, or a CUDA index this host does not have (the message lists
        the valid choices).
    """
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
    Return 'fp32', 'bf16' or 'fp16' for the requested precision on ``device``.

    'auto' is bf16 on CPUs with bf16 matrix units (AMX or AVX512-BF16, see
    :func:`cpu_has_fast_bf16`) and fp32 on other CPUs; on CUDA it is bf16 where the
    device supports it, fp16 otherwise. fp16 on the CPU is refused: its kernels are
    slow and inaccurate there.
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
