"""The benchmark run: every variant and OpenCV SGBM timed side by side, round-robin."""

from __future__ import annotations

from dataclasses import dataclass, field
import os
import platform
import sys
import time
from typing import Any, Callable, Dict, List, Optional, Sequence, Tuple

import cv2
import numpy as np
import torch
from torch.utils.flop_counter import FlopCounterMode

from .bench_data import bench_image, BenchImage
from .bench_stats import gemm_gflops, GemmRate, latency_stats
from .bench_variants import build_estimator, ModelSource, uncompiled, Variant
from ..data.motorcycle import load_motorcycle
from ..evaluation.metrics import disparity_metrics
from ..evaluation.sgbm import SGBMBaseline, SGBMConfig
from ..inference import memory, StereoEstimator
from ..inference.graph_fusion import eager_subnetworks

SCHEMA = 'dr_stereo_bench/1'
ACCURACY_KEYS = ('epe', 'bad1', 'bad2', 'bad3', 'd1', 'density')
#: Targets for the default settings (:func:`summarize_targets`).
TARGET_TIME_RATIO = 3.0
TARGET_BAD2_POINTS = 2.0


@dataclass(frozen=True)
class ModelPlan:
    """The variants of one network, with ``repeats`` per row (None: the settings')."""

    source: ModelSource
    variants: Tuple[Variant, ...]
    repeats: Optional[int] = None


@dataclass(frozen=True)
class BenchSettings:
    """
    What one benchmark run measures.

    :ivar sizes: image size specs (see :mod:`.bench_data`).
    :ivar repeats: timed calls per row (SGBM included); ``warmup``: untimed calls first.
    :ivar device: torch device, or None for the estimator's default ('auto').
    :ivar gemm_size: side of the square matrix product that measures the peak.
    :raises ValueError: for no plan or size, a repeat count < 1 or a negative warm-up.
    """

    plans: Tuple[ModelPlan, ...]
    sizes: Tuple[str, ...] = ('motorcycle', '640x480')
    repeats: int = 10
    warmup: int = 1
    device: Optional[str] = None
    sgbm: SGBMConfig = field(default_factory=SGBMConfig)
    gemm_size: int = 2048
    count_flops: bool = True

    def __post_init__(self) -> None:
        """Reject empty or impossible settings."""
        if not self.plans or not self.sizes:
            msg = 'need at least one model plan and one size'
            raise ValueError(msg)
        repeats = [self.repeats] + [p.repeats for p in self.plans if p.repeats is not None]
        if min(repeats) < 1 or self.warmup < 0 or self.gemm_size < 1:
            msg = 'repeats and gemm_size must be >= 1 and warmup >= 0'
            raise ValueError(msg)


@dataclass
class _Row:
    """A timed row while the run is in progress (mutable, internal)."""

    kind: str
    image: BenchImage
    call: Callable[[], Any]
    repeats: int
    source: Optional[ModelSource] = None
    variant: Optional[Variant] = None
    estimator: Optional[StereoEstimator] = None
    times_ms: List[float] = field(default_factory=list)
    network_ms: List[float] = field(default_factory=list)
    accuracy: Optional[Dict[str, float]] = None
    rounds: frozenset = frozenset()


def run_benchmark(settings: BenchSettings,
                  log: Callable[[str], None] = lambda line: None) -> Dict[str, Any]:
    """
    Run the whole benchmark and return its JSON-ready result; ``log`` gets progress lines.

    :return: ``schema``, ``settings``, ``machine``, ``peak_gflops`` (before and after),
        ``images``, ``rows`` (per variant and size, plus SGBM per size), ``unavailable``,
        ``summary`` (:func:`summarize_targets`) and ``flops_by_module`` (or None).
    :raises FileNotFoundError: when bundled weights or a checkpoint are missing.
    """
    pair = load_motorcycle()
    images = [bench_image(spec, pair) for spec in settings.sizes]
    device = torch.device(settings.device or ('cuda' if torch.cuda.is_available() else 'cpu'))
    log(f'matmul peak ({settings.gemm_size}^2) ...')
    peak_before = measure_peak(settings.gemm_size, device)
    sgbm = SGBMBaseline(settings.sgbm)
    rows: List[_Row] = []
    unavailable: List[Dict[str, str]] = []
    for image in images:
        rows.append(_Row('sgbm', image, _sgbm_call(sgbm, image), settings.repeats))
    for plan in settings.plans:
        for image in images:
            for variant in plan.variants:
                estimator = build_estimator(plan.source, variant, settings.device)
                rows.append(_Row('model', image, _model_call(estimator, image),
                                 plan.repeats or settings.repeats, plan.source, variant,
                                 estimator))
    log(f'{len(rows)} rows; warm-up ...')
    rows = [row for row in rows if _warm_up(row, settings.warmup, unavailable, log)]
    _schedule(rows)
    total_rounds = max(row.repeats for row in rows)
    for round_index in range(total_rounds):
        log(f'round {round_index + 1}/{total_rounds}')
        shift = round_index % len(rows)
        for row in rows[shift:] + rows[:shift]:
            if round_index in row.rounds:
                _timed_call(row)
    peak_after = measure_peak(settings.gemm_size, device)
    peak = {key: max(peak_before[key].gflops, peak_after[key].gflops) for key in peak_before}
    # The side each precision was measured at (smaller where the asked one was too slow).
    peak_sizes = {key: min(peak_before[key].size, peak_after[key].size) for key in peak_before}
    flops = _FlopCache(settings.device) if settings.count_flops else None
    if flops is not None:
        log('counting FLOPs ...')
    result_rows = [_row_result(row, rows, peak, flops) for row in rows]
    result = {
        'schema': SCHEMA,
        'settings': _settings_dict(settings),
        'machine': machine_info(device),
        'peak_gflops': {'best': peak,
                        'before': {k: v.gflops for k, v in peak_before.items()},
                        'after': {k: v.gflops for k, v in peak_after.items()},
                        'matrix_size': settings.gemm_size, 'matrix_sizes': peak_sizes},
        'images': [{'name': im.name, 'method': im.method, 'height': im.size[0],
                    'width': im.size[1], 'ground_truth': im.has_ground_truth}
                   for im in images],
        'rows': result_rows,
        'unavailable': unavailable,
    }
    result['summary'] = summarize_targets(result_rows)
    result['flops_by_module'] = (_default_flops_by_module(
        result['summary'], settings.plans, images, settings.device) if flops else None)
    return result


def measure_peak(size: int, device: torch.device) -> Dict[str, GemmRate]:
    """Return the best matmul GFLOP/s per precision on ``device`` (see :func:`gemm_gflops`)."""
    peak = {'fp32': gemm_gflops(size, torch.float32, device),
            'bf16': gemm_gflops(size, torch.bfloat16, device)}
    if device.type == 'cuda':
        peak['fp16'] = gemm_gflops(size, torch.float16, device)
    return peak


def machine_info(device: torch.device) -> Dict[str, Any]:
    """Return what the times depend on: CPU, threads, library versions, device."""
    cpu = platform.processor() or platform.machine()
    flags: List[str] = []
    try:
        with open('/proc/cpuinfo', encoding='utf-8') as stream:
            for line in stream:
                if line.startswith('model name') and ':' in line:
                    cpu = line.split(':', 1)[1].strip()
                elif line.startswith('flags') and ':' in line:
                    flags = line.split(':', 1)[1].split()
                    break
    except OSError:
        pass
    info = {
        'cpu': cpu, 'cpu_count': os.cpu_count(),
        'amx': sorted(f for f in flags if f.startswith('amx')),
        'torch_threads': torch.get_num_threads(), 'opencv_threads': cv2.getNumThreads(),
        'omp_num_threads': os.environ.get('OMP_NUM_THREADS'),
        'torch': torch.__version__, 'opencv': cv2.__version__, 'numpy': np.__version__,
        'python': sys.version.split()[0], 'device': str(device),
        'mkldnn': bool(torch.backends.mkldnn.is_available()),
        'malloc_reuses_freed_memory': memory.freed_memory_reused(),
    }
    if device.type == 'cuda':
        info['gpu'] = torch.cuda.get_device_name(device)
    return info


def _sgbm_call(sgbm: SGBMBaseline, image: BenchImage) -> Callable[[], Any]:
    return lambda: sgbm.compute(image.left, image.right)


def _model_call(estimator: StereoEstimator, image: BenchImage) -> Callable[[], Any]:
    return lambda: estimator.estimate(image.left, image.right)


def _warm_up(row: _Row, warmup: int, unavailable: List[Dict[str, str]],
             log: Callable[[str], None]) -> bool:
    """Run the untimed calls; return False (and record why) when a compile fails."""
    # A compiled network compiles and fused graphs trace at their first call.
    traces = row.variant is not None and (
        row.variant.compiled or getattr(row.estimator, 'graph_fusion', False)
        or row.variant.backend is not None)  # exports (and quantizes) at the first call
    calls = max(warmup, 1) if traces else warmup
    try:
        for _ in range(calls):
            row.call()
    except Exception as exc:  # inductor fails in many ways (no compiler, codegen, ...)
        if row.variant is None or not row.variant.compiled:
            raise
        reason = failure_reason(exc)
        unavailable.append({'preset': row.source.preset, 'variant': row.variant.name,
                            'size': row.image.name, 'reason': f'unavailable: {reason}'})
        log(f'{row.source.preset} {row.variant.name} {row.image.name}: unavailable: {reason}')
        return False
    return True


def failure_reason(exc: BaseException) -> str:
    """Return 'Type: first line of the message' (at most 200 characters of it)."""
    lines = str(exc).strip().splitlines()
    return f'{type(exc).__name__}: {lines[0][:200]}' if lines else type(exc).__name__


def _schedule(rows: Sequence[_Row]) -> None:
    """Give each row its rounds: all of them, or ``repeats`` spread evenly."""
    total = max(row.repeats for row in rows)
    for row in rows:
        row.rounds = frozenset(int(i * total / row.repeats) for i in range(row.repeats))


def _timed_call(row: _Row) -> None:
    t0 = time.perf_counter()
    output = row.call()
    row.times_ms.append(1e3 * (time.perf_counter() - t0))
    if row.kind == 'model':
        row.network_ms.append(float(output.timings['network']))
        disparity = output.disparity
    else:
        disparity = output
    if row.accuracy is None and row.image.has_ground_truth and (
            row.kind == 'sgbm' or row.source.trained):
        row.accuracy = disparity_metrics(disparity, row.image.disparity, row.image.valid)


class _FlopCache:
    """FLOPs of the network per (weights, size, downscale): base + per update."""

    def __init__(self, device: Optional[str]) -> None:
        self._device = device
        self._cache: Dict[Tuple[ModelSource, str, float], Tuple[float, float]] = {}

    def gflops(self, source: ModelSource, image: BenchImage, downscale: float,
               iterations: int) -> float:
        key = (source, image.name, downscale)
        if key not in self._cache:
            self._cache[key] = count_gflops_per_update(source, image, downscale, self._device)
        base, per_update = self._cache[key]
        return base + iterations * per_update


def count_gflops_per_update(source: ModelSource, image: BenchImage, downscale: float,
                            device: Optional[str] = None) -> Tuple[float, float]:
    """Return (GFLOPs without updates, GFLOPs per update) of one pair, counted at 1 and 2."""
    estimator = build_estimator(source, Variant(precision='fp32', iterations=1,
                                                downscale=downscale), device)
    counts = []
    for iterations in (1, 2):
        estimator.iterations = iterations
        counts.append(count_gflops(estimator, image))
    per_update = counts[1] - counts[0]
    return counts[0] - per_update, per_update


def count_gflops(estimator: StereoEstimator, image: BenchImage) -> float:
    """Return the GFLOPs ``FlopCounterMode`` counts in one (uncompiled) estimate call."""
    return _count_estimate(estimator, image).get_total_flops() / 1e9


def count_gflops_by_module(estimator: StereoEstimator, image: BenchImage) -> Dict[str, float]:
    """Return one estimate's GFLOPs per top-level module (plus ``'(outside modules)'``)."""
    counter = _count_estimate(estimator, image)
    network = uncompiled(estimator.model)
    per_module = counter.get_flop_counts()
    root = type(network).__name__
    parts: Dict[str, float] = {}
    for name, _ in network.named_children():
        flops = sum(per_module.get(f'{root}.{name}', {}).values())
        if flops:
            parts[name] = flops / 1e9
    outside = counter.get_total_flops() / 1e9 - sum(parts.values())
    if outside > 1e-9:
        parts['(outside modules)'] = outside
    return parts


def _count_estimate(estimator: StereoEstimator, image: BenchImage) -> FlopCounterMode:
    """Run one estimate on the uncompiled network under a FLOP counter; return it."""
    compiled = estimator.model
    estimator.model = uncompiled(compiled)
    try:
        # depth 2: per-module counts down to the network's top-level parts. Fused
        # graphs run below the counter, so their eager modules are counted.
        with eager_subnetworks(estimator.model), \
                FlopCounterMode(display=False, depth=2) as counter:
            estimator.estimate(image.left, image.right)
    finally:
        estimator.model = compiled
    return counter


def _default_flops_by_module(summary: Optional[Dict[str, Any]], plans: Sequence[ModelPlan],
                             images: Sequence[BenchImage],
                             device: Optional[str]) -> Optional[Dict[str, Any]]:
    """Return where the default variant's FLOPs go at the judged size, if it ran."""
    if summary is None:
        return None
    plan = next((p for p in plans if p.source.preset == summary['preset']), None)
    image = next((im for im in images if im.name == summary['size']), None)
    if plan is None or image is None:
        return None
    estimator = build_estimator(plan.source, Variant(
        precision='fp32', iterations=summary['iterations'],
        downscale=summary['downscale']), device)
    return {'preset': summary['preset'], 'size': summary['size'],
            'iterations': summary['iterations'], 'downscale': summary['downscale'],
            'gflops': count_gflops_by_module(estimator, image)}


def _row_result(row: _Row, rows: Sequence[_Row], peak: Dict[str, float],
                flops: Optional[_FlopCache]) -> Dict[str, Any]:
    stats = latency_stats(row.times_ms)
    sgbm = next(r for r in rows if r.kind == 'sgbm' and r.image is row.image)
    sgbm_median = latency_stats(sgbm.times_ms).median_ms
    out: Dict[str, Any] = {
        'kind': row.kind, 'size': row.image.name, **stats.to_dict(),
        'x_sgbm': stats.median_ms / sgbm_median,
        'times_ms': [round(t, 3) for t in row.times_ms],
        'accuracy': row.accuracy,
    }
    if row.kind == 'sgbm':
        out.update({'preset': 'sgbm', 'variant': 'sgbm', 'weights': None,
                    'precision': None, 'iterations': None, 'downscale': None,
                    'channels_last': False, 'graph_fusion': False, 'compiled': False,
                    'backend': None,
                    'network_median_ms': None,
                    'accuracy_na': None if row.accuracy is not None else 'no ground truth',
                    'gflops': None, 'gflops_per_s': None, 'peak_fraction': None})
        return out
    estimator = row.estimator
    out.update({
        'preset': row.source.preset, 'variant': row.variant.name,
        'weights': row.source.weights, 'precision': estimator.precision,
        'iterations': estimator.iterations, 'downscale': estimator.downscale,
        'channels_last': estimator.channels_last, 'graph_fusion': estimator.graph_fusion,
        'compiled': row.variant.compiled, 'backend': estimator.backend.value,
        'network_median_ms': latency_stats(row.network_ms).median_ms,
        'accuracy_na': None if row.accuracy is not None else (
            'random init' if not row.source.trained else 'no ground truth'),
        'gflops': None, 'gflops_per_s': None, 'peak_fraction': None,
    })
    if flops is not None:
        gflops = flops.gflops(row.source, row.image, estimator.downscale,
                              estimator.iterations)
        rate = gflops / (stats.median_ms / 1e3)
        out.update({'gflops': gflops, 'gflops_per_s': rate,
                    'peak_fraction': rate / peak[estimator.precision]
                    if estimator.precision in peak else None})
    return out


def summarize_targets(rows: Sequence[Dict[str, Any]], preset: str = 'lite',
                      size: Optional[str] = None) -> Optional[Dict[str, Any]]:
    """
    Judge ``preset``'s default variant against SGBM and the most accurate variant.

    Targets: time <= :data:`TARGET_TIME_RATIO` x SGBM's; bad-2 below SGBM's and within
    :data:`TARGET_BAD2_POINTS` points of the best variant's.

    :param size: judged size (default: 'motorcycle', else the first with GT, else the first).
    :return: None when the rows lack the default variant or SGBM at ``size``.
    """
    if size is None:
        sizes = [r['size'] for r in rows if r['kind'] == 'sgbm']
        scored = [r['size'] for r in rows if r['kind'] == 'sgbm' and r['accuracy']]
        size = 'motorcycle' if 'motorcycle' in sizes else (scored or sizes or [None])[0]
    default = next((r for r in rows if r['kind'] == 'model' and r['preset'] == preset
                    and r['variant'] == 'default' and r['size'] == size), None)
    sgbm = next((r for r in rows if r['kind'] == 'sgbm' and r['size'] == size), None)
    if default is None or sgbm is None:
        return None
    summary: Dict[str, Any] = {
        'preset': preset, 'size': size, 'weights': default['weights'],
        'precision': default['precision'], 'iterations': default['iterations'],
        'downscale': default['downscale'], 'channels_last': default.get('channels_last'),
        'graph_fusion': default.get('graph_fusion'),
        'median_ms': default['median_ms'],
        'sgbm_median_ms': sgbm['median_ms'], 'x_sgbm': default['x_sgbm'],
        'time_ok': default['x_sgbm'] <= TARGET_TIME_RATIO,
        'gflops': default.get('gflops'), 'floor_ms': None, 'floor_x_sgbm': None,
        'bad2': None, 'sgbm_bad2': None, 'best_variant': None, 'best_bad2': None,
        'beats_sgbm': None, 'points_from_best': None, 'accuracy_ok': None,
    }
    if default.get('peak_fraction'):
        # The time its FLOPs take at the matmul peak of its precision measured in the
        # same run: a lower bound for these kernels on this machine, so above the
        # target it rules the target out for the network at these settings.
        summary['floor_ms'] = default['median_ms'] * default['peak_fraction']
        summary['floor_x_sgbm'] = summary['floor_ms'] / sgbm['median_ms']
    if default['accuracy'] is None or sgbm['accuracy'] is None:
        return summary
    scored = [r for r in rows if r['kind'] == 'model' and r['preset'] == preset
              and r['size'] == size and r['accuracy'] is not None]
    best = min(scored, key=lambda r: r['accuracy']['bad2'])
    bad2, sgbm_bad2 = default['accuracy']['bad2'], sgbm['accuracy']['bad2']
    points = 100.0 * (bad2 - best['accuracy']['bad2'])
    summary.update({
        'bad2': bad2, 'sgbm_bad2': sgbm_bad2, 'best_variant': best['variant'],
        'best_bad2': best['accuracy']['bad2'], 'beats_sgbm': bad2 < sgbm_bad2,
        'points_from_best': points, 'accuracy_ok': bad2 < sgbm_bad2 and
        points <= TARGET_BAD2_POINTS,
    })
    return summary


def _settings_dict(settings: BenchSettings) -> Dict[str, Any]:
    return {
        'sizes': list(settings.sizes), 'repeats': settings.repeats,
        'warmup': settings.warmup, 'device': settings.device,
        'gemm_size': settings.gemm_size, 'count_flops': settings.count_flops,
        'sgbm': {'description': SGBMBaseline(settings.sgbm).describe(),
                 'num_disparities': settings.sgbm.search_range,
                 'block_size': settings.sgbm.block_size, 'mode': settings.sgbm.mode},
        'plans': [{'preset': p.source.preset, 'weights': p.source.weights,
                   'repeats': p.repeats or settings.repeats,
                   'variants': [v.name for v in p.variants]} for p in settings.plans],
        'order': 'round-robin: each round calls every row once, starting one row later',
        'flops': 'FlopCounterMode (convolutions and matrix products, 2 per multiply-add) '
                 'at 1 and 2 updates, linear in updates',
    }
