"""Evaluate an estimator and the SGBM baseline side by side on pairs with ground truth."""

from __future__ import annotations

from pathlib import Path
import re
import time
from typing import Any, Dict, Iterable, List, Optional, Set, Tuple, Union

import numpy as np

from .metrics import (_errors_and_uncertainty, disparity_metrics, expected_calibration_error,
                      GATE_TARGETS, gating_table, reliability_bins, risk_coverage,
                      uncertainty_metrics, valid_ground_truth)
from .sgbm import disparities_for, round_up_disparities, SGBMBaseline, SGBMConfig
from .. import visualization as vis
from ..data.pair import StereoPair

DISPARITY_KEYS = ('epe', 'bad1', 'bad2', 'bad3', 'd1', 'density')
UNCERTAINTY_KEYS = ('auc', 'oracle_auc', 'random_auc', 'pue')
METRIC_KEYS = DISPARITY_KEYS + UNCERTAINTY_KEYS + ('runtime_ms',)


def evaluate_pairs(estimator: Any, pairs: Iterable[StereoPair], *,
                   sgbm: Union[str, SGBMConfig, None] = 'auto', auc_threshold: float = 2.0,
                   sparsification_steps: int = 20, warmup: bool = True,
                   save_dir: Optional[Union[str, Path]] = None,
                   max_error: float = 8.0) -> Dict[str, Any]:
    """
    Run the estimator and SGBM on every pair and compute all metrics.

    :param estimator: has ``estimate(left, right)`` giving ``disparity``,
        ``uncertainty`` and optionally ``timings['total']`` (ms); optionally ``describe()``.
    :param sgbm: 'auto' (a range covering the GT or the dataset's ndisp), an
        :class:`SGBMConfig`, or None to skip the baseline.
    :param auc_threshold: bad-pixel threshold (px) of the AUC and the gating.
    :param save_dir: when set, write colourised PNGs of every pair there.
    :return: ``count``, ``settings``, ``model`` and ``sgbm`` (means over pairs, or None)
        and per-pair ``pairs``; rates in [0, 1].
    :raises ValueError: for no pairs, a pair without ground truth or a bad ``sgbm``.
    """
    if not (sgbm is None or sgbm == 'auto' or isinstance(sgbm, SGBMConfig)):
        msg = f"sgbm must be 'auto', an SGBMConfig or None, got {sgbm!r}"
        raise ValueError(msg)
    save_path = None if save_dir is None else Path(save_dir)
    results: List[Dict[str, Any]] = []
    pooled = _PooledPixels(auc_threshold)
    sgbm_names = set()
    for index, pair in enumerate(pairs):
        pair.require_ground_truth()
        if index == 0 and warmup:
            estimator.estimate(pair.left, pair.right)
        entry: Dict[str, Any] = {'name': pair.name, 'height': pair.size[0],
                                 'width': pair.size[1]}
        t0 = time.perf_counter()
        result = estimator.estimate(pair.left, pair.right)
        wall_ms = 1e3 * (time.perf_counter() - t0)
        model = _model_scores(result, pair, wall_ms, auc_threshold, sparsification_steps)
        pooled.add(result.disparity, result.uncertainty, pair)
        entry['model'] = model
        sgbm_disp = None
        if sgbm is not None:
            entry['sgbm'], sgbm_disp, name = _sgbm_scores(sgbm, pair)
            sgbm_names.add(name)
        else:
            entry['sgbm'] = None
        if save_path is not None:
            entry['files'] = save_previews(save_path, pair, result.disparity,
                                           result.uncertainty, sgbm_disp, max_error)
        results.append(entry)
    if not results:
        msg = 'no pairs to evaluate'
        raise ValueError(msg)
    return _summary(estimator, results, pooled, sgbm is not None, sgbm_names,
                    auc_threshold, sparsification_steps)


def _model_scores(result: Any, pair: StereoPair, wall_ms: float, auc_threshold: float,
                  sparsification_steps: int) -> Dict[str, Any]:
    """Return the estimator's metrics on one pair (``wall_ms`` without its own timing)."""
    model = disparity_metrics(result.disparity, pair.disparity, pair.valid)
    model.update(uncertainty_metrics(result.disparity, pair.disparity,
                                     result.uncertainty, pair.valid,
                                     threshold=auc_threshold,
                                     steps=sparsification_steps))
    model['runtime_ms'] = float(getattr(result, 'timings', {}).get('total', wall_ms))
    model['gating'] = gating_table(result.disparity, pair.disparity, result.uncertainty,
                                   pair.valid, bad_threshold=auc_threshold)
    return model


def _sgbm_scores(sgbm: Union[str, SGBMConfig], pair: StereoPair
                 ) -> Tuple[Dict[str, Any], np.ndarray, str]:
    """Run SGBM on one pair (after a warm-up); return its metrics, disparity and name."""
    matcher = SGBMBaseline(_sgbm_config(sgbm, pair))
    matcher.compute(pair.left, pair.right)  # warm-up (allocations)
    sgbm_disp, sgbm_ms = matcher.compute_timed(pair.left, pair.right)
    scores: Dict[str, Any] = disparity_metrics(sgbm_disp, pair.disparity, pair.valid)
    scores.update(dict.fromkeys(UNCERTAINTY_KEYS))
    scores['runtime_ms'] = sgbm_ms
    scores['num_disparities'] = matcher.config.search_range
    return scores, sgbm_disp, matcher.describe()


def _summary(estimator: Any, results: List[Dict[str, Any]], pooled: '_PooledPixels',
             with_sgbm: bool, sgbm_names: Set[str], auc_threshold: float,
             sparsification_steps: int) -> Dict[str, Any]:
    """Return :func:`evaluate_pairs`' result from the per-pair ``results``."""
    describe = getattr(estimator, 'describe', None)
    summary = {
        'count': len(results),
        'settings': {'auc_threshold': auc_threshold,
                     'sparsification_steps': sparsification_steps,
                     'pue_ground_truth': 'sigmoid(1.5 * |d_gt - d| - 3.0)',
                     'holes': 'every valid-GT pixel counts; a hole is an error'},
        'model': {'name': describe() if callable(describe) else type(estimator).__name__,
                  **_mean(r['model'] for r in results),
                  'gating': _mean_gating([r['model']['gating'] for r in results]),
                  'calibration': pooled.summary()},
        'sgbm': None,
        'pairs': results,
    }
    if with_sgbm:
        name = '; '.join(sorted(sgbm_names)) if len(sgbm_names) <= 3 else \
            f'OpenCV StereoSGBM ({len(sgbm_names)} search ranges)'
        summary['sgbm'] = {'name': name, **_mean(r['sgbm'] for r in results)}
    return summary


class _PooledPixels:
    """The counted pixels of every pair, for calibration and error-rate gate numbers."""

    def __init__(self, bad_threshold: float) -> None:
        self.bad_threshold = bad_threshold
        self.probability: List[np.ndarray] = []
        self.bad: List[np.ndarray] = []
        self.gate = {t: [0, 0, 0] for t in GATE_TARGETS}  # kept, kept bad, counted

    def add(self, disparity: np.ndarray, uncertainty: np.ndarray,
            pair: StereoPair) -> None:
        # Here, not at the top: importing the inference package loads torch, which
        # dr-stereo-eval --help should not wait for.
        from ..inference.uncertainty_map import error_rate_gate

        err, _, u = _errors_and_uncertainty(disparity, pair.disparity, uncertainty,
                                            pair.valid)
        bad = err > self.bad_threshold
        finite = np.isfinite(u)
        self.probability.append(u[finite])
        self.bad.append(bad[finite])
        counted = valid_ground_truth(pair.disparity, pair.valid)
        for target, sums in self.gate.items():
            kept = error_rate_gate(uncertainty, target)[counted]  # per frame, as the node
            sums[0] += int(kept.sum())
            sums[1] += int(bad[kept].sum())
            sums[2] += int(kept.size)

    def summary(self) -> Dict[str, Any]:
        """
        Return ECE (10 equal-mass bins), reliability bins, risk-coverage and gate outcomes.

        ``gate`` rows: ``target``, ``achieved`` bad rate of the kept pixels (None if none
        kept) and ``kept`` fraction, pooled over pairs.
        """
        probability = np.concatenate(self.probability)
        bad = np.concatenate(self.bad)
        if probability.size == 0:
            return {}
        return {
            'ece': expected_calibration_error(probability, bad, 10),
            'reliability': reliability_bins(probability, bad, 10),
            'risk_coverage': risk_coverage(bad, probability),
            'gate': [{'target': t, 'achieved': (k_bad / kept) if kept else None,
                      'kept': kept / max(total, 1)}
                     for t, (kept, k_bad, total) in self.gate.items()],
            'bad_threshold': self.bad_threshold,
        }


def _sgbm_config(sgbm: Union[str, SGBMConfig], pair: StereoPair) -> SGBMConfig:
    if isinstance(sgbm, SGBMConfig):
        return sgbm
    ndisp = pair.metadata.get('ndisp') if pair.metadata else None
    if ndisp:
        return SGBMConfig(num_disparities=round_up_disparities(ndisp))
    return SGBMConfig(num_disparities=disparities_for(pair.disparity[pair.valid]))


def _mean(rows: Iterable[Dict[str, Any]],
          keys: Iterable[str] = METRIC_KEYS) -> Dict[str, Optional[float]]:
    rows = list(rows)
    out: Dict[str, Optional[float]] = {}
    for key in keys:
        values = [r[key] for r in rows if r.get(key) is not None]
        out[key] = float(np.mean(values)) if values else None
    return out


def _mean_gating(tables: List[List[Dict[str, Any]]]) -> List[Dict[str, Optional[float]]]:
    """Average :func:`gating_table` rows over pairs (a pair keeping nothing has no error)."""
    rows = []
    for index, first in enumerate(tables[0]):
        same = [table[index] for table in tables]
        rows.append({'threshold': first['threshold'],
                     **_mean(same, keys=('kept', 'bad', 'epe'))})
    return rows


def save_previews(directory: Path, pair: StereoPair, disparity: np.ndarray,
                  uncertainty: np.ndarray, sgbm_disparity: Optional[np.ndarray] = None,
                  max_error: float = 8.0) -> Dict[str, str]:
    """
    Write colourised PNGs ``<name>_<kind>.png`` of one pair to ``directory``, panel included.

    :param uncertainty: the model's U in [0, 1]; ``sgbm_disparity``: NaN holes, or None.
    :return: kind -> file path.
    """
    stem = re.sub(r'[^A-Za-z0-9_.-]+', '_', pair.name).strip('_') or 'pair'
    gt_finite = pair.disparity[pair.valid]
    vmax = float(gt_finite.max()) if gt_finite.size else float(np.nanmax(disparity))
    images = {
        'left': pair.left,
        'gt': vis.colourize_disparity(pair.disparity, 0.0, vmax),
        'model_disparity': vis.colourize_disparity(disparity, 0.0, vmax),
        'model_error': vis.colourize_error(np.abs(disparity - pair.disparity), max_error,
                                           pair.valid),
        'model_uncertainty': vis.colourize_uncertainty(uncertainty),
    }
    if sgbm_disparity is not None:
        images['sgbm_disparity'] = vis.colourize_disparity(sgbm_disparity, 0.0, vmax)
        images['sgbm_error'] = vis.colourize_error(np.abs(sgbm_disparity - pair.disparity),
                                                   max_error, pair.valid)
    files = {kind: str(vis.write_png(directory / f'{stem}_{kind}.png', image))
             for kind, image in images.items()}
    labels = {'left': 'left', 'gt': 'ground truth', 'model_disparity': 'DR-Stereo',
              'model_error': f'DR-Stereo error (0-{max_error:g} px)',
              'model_uncertainty': 'DR-Stereo uncertainty', 'sgbm_disparity': 'SGBM',
              'sgbm_error': f'SGBM error (0-{max_error:g} px)'}
    order = ['left', 'gt', 'model_disparity', 'model_error', 'model_uncertainty',
             'sgbm_disparity', 'sgbm_error']
    kinds = [k for k in order if k in images]
    panel = vis.side_by_side([images[k] for k in kinds], [labels[k] for k in kinds],
                             columns=4 if len(kinds) > 4 else len(kinds))
    files['panel'] = str(vis.write_png(directory / f'{stem}_panel.png', panel))
    return files
