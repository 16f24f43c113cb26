"""Peak memory of one inference, the downscale that fits a budget, and malloc (docs/memory.md)."""

from __future__ import annotations

import ctypes
from dataclasses import dataclass
import math
import os
import platform
import sys
import threading
from typing import Dict, Optional, Sequence, Tuple
import warnings

from .backends import Backend
from ..model.config import Architecture

MIB = 1 << 20

#: Channels of the 3-D volumes alive at once (group-wise volume, its stem and the
#: attention-weighted copy), each ``bins x H/4 x W/4``.
VOLUME_CHANNELS = 24

#: Cost-volume bins assumed for a network without a config (the lite preset's).
DEFAULT_BINS = 48

#: The automatic budget: this fraction of the memory available at start, at most
#: :data:`AUTO_BUDGET_CAP_MB`.
AUTO_BUDGET_FRACTION = 0.25
AUTO_BUDGET_CAP_MB = 3072

#: Fitted eager peak from which a torch inference maps its large blocks
#: (:func:`map_large_blocks`); its peak is then scaled by
#: :data:`MAPPED_PEAK_FACTOR` (fp32 only).
LARGE_INFERENCE_BYTES = 2 << 30
MAPPED_PEAK_FACTOR = {'fp32': 0.7}

#: Internal downscale factors tried, largest first, as fractions of the user's.
DOWNSCALE_STEPS: Tuple[float, ...] = (1.0, 0.875, 0.75, 0.625, 0.5, 0.4375, 0.375,
                                      0.3125, 0.25, 0.1875, 0.125)


@dataclass(frozen=True)
class PeakCoefficients:
    """Fitted terms of one mode: MiB fixed, bytes per pixel, per 1/4-res pixel and column."""

    fixed_mb: float
    per_pixel: float
    per_column: float
    value_bytes: int


#: (precision, fused) -> coefficients, fitted on the torch backend (docs/memory.md).
COEFFICIENTS: Dict[Tuple[str, bool], PeakCoefficients] = {
    ('bf16', False): PeakCoefficients(33.4, 704.8, 8.73, 2),
    ('bf16', True): PeakCoefficients(43.1, 2438.7, 8.73, 2),
    ('fp32', False): PeakCoefficients(123.1, 1050.1, 17.46, 4),
    ('fp16', False): PeakCoefficients(33.4, 704.8, 8.73, 2),
}

#: The fast network's terms (no 3-D volume; fitted in fp32, used for every precision).
FAST_COEFFICIENTS = PeakCoefficients(20.0, 350.0, 0.0, 4)

#: Factor on the fp32 torch model for each runtime (the ONNX ones plan their own buffers).
RUNTIME_FACTOR = {Backend.TORCH: 1.0, Backend.ONNXRUNTIME: 1.5, Backend.OPENVINO: 1.5}


def padded_size(height: int, width: int, multiple: int = 32) -> Tuple[int, int]:
    """Return ``(height, width)`` rounded up to a multiple of ``multiple``."""
    return -(-height // multiple) * multiple, -(-width // multiple) * multiple


def inference_peak_bytes(height: int, width: int, *, disparity_bins: int = DEFAULT_BINS,
                         precision: str = 'bf16', fused: bool = False,
                         backend: Backend = Backend.TORCH,
                         architecture: Architecture = Architecture.IGEV) -> int:
    """
    Predict the peak bytes of one inference above the loaded estimator.

    :param disparity_bins: cost-volume bins (``max_disp / 4``).
    :param precision: 'bf16', 'fp16', 'fp32' or 'int8' (counted as fp32).
    :param architecture: the network's; ``FAST`` has its own terms.
    :raises ValueError: for a size below one pixel or an unknown precision.
    """
    if architecture is Architecture.FAST:
        return int(_fast_peak(height, width) * RUNTIME_FACTOR[backend])
    peak = _fitted_peak(height, width, disparity_bins, precision, fused, backend)
    if not fused and backend is Backend.TORCH and peak >= LARGE_INFERENCE_BYTES:
        fitted_precision = 'fp32' if precision == 'int8' else precision
        peak *= MAPPED_PEAK_FACTOR.get(fitted_precision, 1.0)
    return int(peak * RUNTIME_FACTOR[backend])


def maps_large_blocks(height: int, width: int, *, disparity_bins: int = DEFAULT_BINS,
                      precision: str = 'bf16', backend: Backend = Backend.TORCH,
                      architecture: Architecture = Architecture.IGEV) -> bool:
    """Return whether a torch inference of this size maps its large blocks (eager peak)."""
    if architecture is Architecture.FAST:
        return backend is Backend.TORCH and _fast_peak(height, width) >= LARGE_INFERENCE_BYTES
    return backend is Backend.TORCH and _fitted_peak(
        height, width, disparity_bins, precision, False, backend) >= LARGE_INFERENCE_BYTES


def _fast_peak(height: int, width: int) -> float:
    """Return the fast network's fitted peak in bytes."""
    if height < 1 or width < 1:
        msg = f'image size must be positive, got {height}x{width}'
        raise ValueError(msg)
    h, w = padded_size(height, width)
    return FAST_COEFFICIENTS.fixed_mb * MIB + FAST_COEFFICIENTS.per_pixel * h * w


def _fitted_peak(height: int, width: int, disparity_bins: int, precision: str,
                 fused: bool, backend: Backend) -> float:
    """Return the fitted terms' peak in bytes (torch, freed memory reused)."""
    if height < 1 or width < 1:
        msg = f'image size must be positive, got {height}x{width}'
        raise ValueError(msg)
    precision = 'fp32' if precision == 'int8' or backend is not Backend.TORCH else precision
    key = (precision, fused and precision == 'bf16')
    if key not in COEFFICIENTS:
        msg = f'no memory model for precision {precision!r}'
        raise ValueError(msg)
    c = COEFFICIENTS[key]
    h, w = padded_size(height, width)
    quarter = (h // 4) * (w // 4)
    volume = quarter * disparity_bins * VOLUME_CHANNELS * c.value_bytes
    correlation = quarter * (w // 4) * c.per_column
    return c.fixed_mb * MIB + c.per_pixel * h * w + volume + correlation


def available_memory_bytes(meminfo: str = '/proc/meminfo') -> Optional[int]:
    """Return the kernel's MemAvailable in bytes, None where it cannot be read."""
    try:
        with open(meminfo, encoding='ascii') as stream:
            for line in stream:
                if line.startswith('MemAvailable:'):
                    return int(line.split()[1]) * 1024
    except (OSError, ValueError, IndexError):
        return None
    return None


def resolve_budget_bytes(max_memory_mb: int, available: Optional[int] = None) -> int:
    """
    Return the budget in bytes; 0 = :data:`AUTO_BUDGET_FRACTION` of available, capped.

    :raises ValueError: for a negative setting.
    """
    if max_memory_mb < 0:
        msg = f'max_memory_mb must be >= 0 (0 = automatic), got {max_memory_mb}'
        raise ValueError(msg)
    if max_memory_mb:
        return int(max_memory_mb) * MIB
    cap = AUTO_BUDGET_CAP_MB * MIB
    available = available_memory_bytes() if available is None else available
    return cap if available is None else int(min(cap, AUTO_BUDGET_FRACTION * available))


def fitting_downscale(height: int, width: int, requested: float, budget_bytes: int, *,
                      steps: Sequence[float] = DOWNSCALE_STEPS, **mode) -> float:
    """
    Return the largest ``requested * step`` whose inference fits ``budget_bytes``.

    ``mode``: :func:`inference_peak_bytes`' keyword arguments.

    :raises MemoryError: when even the smallest step does not fit.
    """
    for step in steps:
        factor = requested * step
        h = max(1, int(round(height * factor)))
        w = max(1, int(round(width * factor)))
        if inference_peak_bytes(h, w, **mode) <= budget_bytes:
            return factor
    smallest = inference_peak_bytes(max(1, round(height * requested * steps[-1])),
                                    max(1, round(width * requested * steps[-1])), **mode)
    msg = (f'a {width}x{height} pair needs {math.ceil(smallest / MIB)} MiB even at '
           f'downscale {requested * steps[-1]:g}, over the {budget_bytes // MIB} MiB '
           'budget; raise max_memory_mb or lower downscale')
    raise MemoryError(msg)


# --- the process's malloc ------------------------------------------------------
#: ``mallopt`` parameters (glibc ``malloc.h``) and the values set, in this order.
M_TRIM_THRESHOLD = -1
M_MMAP_MAX = -4
M_ARENA_MAX = -8
MALLOC_SETTINGS = ((M_TRIM_THRESHOLD, 1 << 30), (M_MMAP_MAX, 0), (M_ARENA_MAX, 1))

#: While large blocks are mapped (:func:`map_large_blocks`): blocks from 4 MiB up are
#: mapped on their own, and freed memory above 128 KiB at the heap's top is returned.
M_MMAP_THRESHOLD = -3
LARGE_BLOCK_SETTINGS = ((M_MMAP_MAX, 1 << 16), (M_MMAP_THRESHOLD, 4 << 20),
                        (M_TRIM_THRESHOLD, 128 << 10))

#: Environment variable that, set to ``default``, keeps glibc's defaults.
ENVIRONMENT_VARIABLE = 'DR_STEREO_MALLOC'

_lock = threading.Lock()
_attempted = False
_changed = False  # at least one setting took effect: the process is not as it was
_applied = False  # all of them did
_opted_out = False
_large_blocks_mapped = False


def reuse_freed_memory() -> bool:
    """
    Make ``malloc`` keep freed memory, process-wide and for good; return if in effect.

    Only the first call acts; call it before threads start. Not in effect after
    :func:`keep_default_malloc`, with ``DR_STEREO_MALLOC=default`` or off glibc.
    """
    global _attempted, _changed, _applied
    with _lock:
        if _attempted:
            return _applied
        _attempted = True
        choice = os.environ.get(ENVIRONMENT_VARIABLE, '').strip().lower()
        if choice not in ('', 'default', 'reuse'):
            warnings.warn(f'{ENVIRONMENT_VARIABLE}={choice!r} is neither "default" nor '
                          '"reuse"; reusing freed memory', RuntimeWarning)
        if _opted_out or choice == 'default' or not _is_glibc():
            return False
        try:
            mallopt = ctypes.CDLL(None).mallopt
        except (AttributeError, OSError):
            return False
        mallopt.argtypes = (ctypes.c_int, ctypes.c_int)
        mallopt.restype = ctypes.c_int
        # mallopt returns 1 on success; glibc applies each setting on its own.
        results = [mallopt(parameter, value) == 1 for parameter, value in MALLOC_SETTINGS]
        _changed = any(results)
        _applied = all(results)
        return _applied


def map_large_blocks(enabled: bool) -> bool:
    """Map large blocks (True) or reuse freed memory (False), process-wide; return if acted."""
    global _large_blocks_mapped
    with _lock:
        if not _applied:
            return False
        if enabled == _large_blocks_mapped:
            return True
        mallopt = ctypes.CDLL(None).mallopt
        mallopt.argtypes = (ctypes.c_int, ctypes.c_int)
        mallopt.restype = ctypes.c_int
        for parameter, value in (LARGE_BLOCK_SETTINGS if enabled else MALLOC_SETTINGS[:2]):
            mallopt(parameter, value)
        _large_blocks_mapped = enabled
        return True


def freed_memory_reused() -> bool:
    """Return whether :func:`reuse_freed_memory` is in effect in this process."""
    return _applied


def keep_default_malloc() -> None:
    """Make later :func:`reuse_freed_memory` calls no-ops; RuntimeError if already changed."""
    global _opted_out
    with _lock:
        if _changed:
            msg = 'malloc already reuses freed memory in this process; it cannot be undone'
            raise RuntimeError(msg)
        _opted_out = True


def _is_glibc() -> bool:
    """Return whether this process runs on glibc (whose ``mallopt`` this module sets)."""
    return sys.platform.startswith('linux') and platform.libc_ver()[0] == 'glibc'
