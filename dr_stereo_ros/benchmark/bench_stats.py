"""Latency statistics and the matmul peak of the benchmark."""

from __future__ import annotations

from dataclasses import asdict, dataclass
import time
from typing import Any, Dict, NamedTuple, Sequence

import numpy as np
import torch


@dataclass(frozen=True)
class LatencyStats:
    """Summary of repeated wall times (ms), with ``pairs_per_s`` the sequential throughput."""

    count: int
    median_ms: float
    p90_ms: float
    mean_ms: float
    min_ms: float
    pairs_per_s: float

    def to_dict(self) -> Dict[str, Any]:
        """Return the plain-dict form (JSON-ready)."""
        return asdict(self)


def median(values: Sequence[float]) -> float:
    """Return the median of ``values``, which must not be empty (ValueError)."""
    return percentile(values, 50.0)


def percentile(values: Sequence[float], q: float) -> float:
    """Return the ``q``-th (0-100) percentile of ``values`` as numpy does; ValueError if empty."""
    data = np.asarray(values, dtype=np.float64)
    if data.size == 0:
        msg = 'need at least one value'
        raise ValueError(msg)
    if not 0.0 <= q <= 100.0:
        msg = f'percentile must be in [0, 100], got {q}'
        raise ValueError(msg)
    return float(np.percentile(data, q))


def latency_stats(times_ms: Sequence[float]) -> LatencyStats:
    """Summarise positive wall times (ms), one per call; ValueError if none or not positive."""
    data = np.asarray(times_ms, dtype=np.float64)
    if data.size == 0:
        msg = 'need at least one time'
        raise ValueError(msg)
    if not np.all(data > 0):
        msg = f'times must be > 0 ms, got {data.min()}'
        raise ValueError(msg)
    return LatencyStats(count=int(data.size), median_ms=median(data),
                        p90_ms=percentile(data, 90.0), mean_ms=float(data.mean()),
                        min_ms=float(data.min()), pairs_per_s=float(1e3 * data.size / data.sum()))


class GemmRate(NamedTuple):
    """A matrix-product rate and the matrix side it was measured at."""

    gflops: float
    size: int


def gemm_gflops(size: int, dtype: torch.dtype, device: torch.device, *,
                repeats: int = 5, warmup: int = 2, max_seconds: float = 10.0) -> GemmRate:
    """
    Return the best GFLOP/s of a square ``dtype`` matrix product on ``device``, and its side.

    The side is ``size``, halved (from a 128-side probe) until all calls fit ``max_seconds``.

    :raises ValueError: for a size or repeats below 1 or a non-positive budget.
    """
    if size < 1 or repeats < 1 or not max_seconds > 0:
        msg = (f'size and repeats must be >= 1 and max_seconds > 0, got {size}, {repeats} '
               f'and {max_seconds}')
        raise ValueError(msg)
    probe = 128
    if size > probe:
        seconds = _best_product_seconds(probe, dtype, device, repeats=2, warmup=1)
        calls = warmup + repeats
        while size > probe and calls * seconds * (size / probe) ** 3 > max_seconds:
            size = max(size // 2, probe)
    best = _best_product_seconds(size, dtype, device, repeats=repeats, warmup=warmup)
    return GemmRate(2.0 * size ** 3 / best / 1e9, size)


def _best_product_seconds(size: int, dtype: torch.dtype, device: torch.device, *,
                          repeats: int, warmup: int) -> float:
    """Return the fastest of ``repeats`` timed ``size``-square products (after warm-up)."""
    generator = torch.Generator().manual_seed(0)
    a = torch.randn(size, size, generator=generator).to(device=device, dtype=dtype)
    b = torch.randn(size, size, generator=generator).to(device=device, dtype=dtype)
    best = float('inf')
    with torch.inference_mode():
        for index in range(warmup + repeats):
            _synchronize(device)
            t0 = time.perf_counter()
            torch.matmul(a, b)
            _synchronize(device)
            if index >= warmup:
                best = min(best, time.perf_counter() - t0)
    return max(best, 1e-9)


def _synchronize(device: torch.device) -> None:
    if device.type == 'cuda':
        torch.cuda.synchronize(device)
