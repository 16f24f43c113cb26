"""
Disparity and uncertainty metrics on (H, W) numpy arrays.

GT counts where finite and ``valid``; a non-finite prediction (a hole) is an error
for every threshold, ``|gt|`` in the EPE. Metrics raise ValueError on mismatched
shapes or when no pixel has valid ground truth.
"""

from __future__ import annotations

from typing import Dict, List, Optional, Sequence, Tuple

import numpy as np

# Defined in the leaf module so training's validation can use them too; re-exported.
from ..sparsification import sparsification_auc, sparsification_curve  # noqa: F401

# Paper Eq. 2: U_gt = sigmoid(a * |d_gt - d| - thr), best with a = 1.5, thr = 3.0.
PUE_SLOPE = 1.5
PUE_OFFSET = 3.0
#: The node's ``uncertainty_threshold`` values that :func:`gating_table` reports; 0.5
#: (the default) is where U_gt says an error of 2 px.
GATING_THRESHOLDS = (0.1, 0.2, 0.3, 0.5, 0.7, 0.9)


def valid_ground_truth(gt: np.ndarray, valid: Optional[np.ndarray] = None) -> np.ndarray:
    """Return where ground truth counts: finite and ``valid``; ValueError if shapes differ."""
    gt = np.asarray(gt)
    mask = np.isfinite(gt)
    if valid is not None:
        valid = np.asarray(valid, bool)
        if valid.shape != gt.shape:
            msg = f'valid mask shape {valid.shape} differs from ground truth {gt.shape}'
            raise ValueError(msg)
        mask &= valid
    return mask


def _errors(pred: np.ndarray, gt: np.ndarray,
            valid: Optional[np.ndarray]) -> Tuple[np.ndarray, np.ndarray]:
    """Absolute errors (inf for holes) and ground truth on the counted pixels."""
    pred = np.asarray(pred, np.float64)
    gt = np.asarray(gt, np.float64)
    if pred.shape != gt.shape:
        msg = f'prediction shape {pred.shape} differs from ground truth {gt.shape}'
        raise ValueError(msg)
    mask = valid_ground_truth(gt, valid)
    if not mask.any():
        msg = 'no pixel has valid ground truth'
        raise ValueError(msg)
    p, g = pred[mask], gt[mask]
    err = np.abs(p - g)
    err[~np.isfinite(p)] = np.inf
    return err, g


def _errors_and_uncertainty(pred: np.ndarray, gt: np.ndarray, uncertainty: np.ndarray,
                            valid: Optional[np.ndarray]
                            ) -> Tuple[np.ndarray, np.ndarray, np.ndarray]:
    """:func:`_errors` and the uncertainty on the same counted pixels."""
    uncertainty = np.asarray(uncertainty, np.float64)
    if uncertainty.shape != np.shape(gt):
        msg = f'uncertainty shape {uncertainty.shape} differs from ground truth {np.shape(gt)}'
        raise ValueError(msg)
    err, g = _errors(pred, gt, valid)
    return err, g, uncertainty[valid_ground_truth(gt, valid)]


def endpoint_error(pred: np.ndarray, gt: np.ndarray,
                   valid: Optional[np.ndarray] = None) -> float:
    """Return the mean absolute disparity error (EPE) over valid-GT pixels."""
    err, g = _errors(pred, gt, valid)
    holes = ~np.isfinite(err)
    err[holes] = np.abs(g[holes])
    return float(err.mean())


def bad_pixel_rate(pred: np.ndarray, gt: np.ndarray, threshold: float,
                   valid: Optional[np.ndarray] = None) -> float:
    """Return the fraction of valid-GT pixels with ``|d - gt| > threshold`` (px) or a hole."""
    err, _ = _errors(pred, gt, valid)
    return float(np.mean(err > threshold))


def d1_error(pred: np.ndarray, gt: np.ndarray, valid: Optional[np.ndarray] = None) -> float:
    """Return KITTI's D1: the fraction with error > 3 px and > 5 % of gt, or a hole."""
    err, g = _errors(pred, gt, valid)
    return float(np.mean((err > 3.0) & (err > 0.05 * np.abs(g))))


def density(pred: np.ndarray, gt: np.ndarray, valid: Optional[np.ndarray] = None) -> float:
    """Return the fraction of valid-GT pixels that have a finite prediction."""
    err, _ = _errors(pred, gt, valid)
    return float(np.mean(np.isfinite(err)))


def disparity_metrics(pred: np.ndarray, gt: np.ndarray,
                      valid: Optional[np.ndarray] = None) -> Dict[str, float]:
    """Return ``epe``, ``bad1``, ``bad2``, ``bad3``, ``d1``, ``density`` (rates in [0, 1])."""
    err, g = _errors(pred, gt, valid)
    finite = np.isfinite(err)
    epe_err = np.where(finite, err, np.abs(g))
    return {
        'epe': float(epe_err.mean()),
        'bad1': float(np.mean(err > 1.0)),
        'bad2': float(np.mean(err > 2.0)),
        'bad3': float(np.mean(err > 3.0)),
        'd1': float(np.mean((err > 3.0) & (err > 0.05 * np.abs(g)))),
        'density': float(np.mean(finite)),
    }


def ground_truth_uncertainty(abs_error: np.ndarray, slope: float = PUE_SLOPE,
                             offset: float = PUE_OFFSET) -> np.ndarray:
    """Return U_gt = sigmoid(slope * |d_gt - d| - offset) of ``abs_error`` (1 for inf)."""
    z = slope * np.asarray(abs_error, np.float64) - offset
    with np.errstate(over='ignore'):
        return 1.0 / (1.0 + np.exp(-z))


def uncertainty_metrics(pred: np.ndarray, gt: np.ndarray, uncertainty: np.ndarray,
                        valid: Optional[np.ndarray] = None, *, threshold: float = 2.0,
                        steps: int = 20) -> Dict[str, float]:
    """
    Return the sparsification AUCs of the bad-``threshold`` rate and the PUE.

    :return: ``auc`` (by U), ``oracle_auc`` (by error), ``random_auc`` (the rate),
        ``pue`` (mean ``|U - U_gt|``, 1 where U is not finite).
    """
    err, _, u = _errors_and_uncertainty(pred, gt, uncertainty, valid)
    is_error = err > threshold
    u_gt = ground_truth_uncertainty(err)
    pue = np.where(np.isfinite(u), np.abs(u - u_gt), 1.0)
    return {
        'auc': sparsification_auc(is_error, u, steps),
        'oracle_auc': sparsification_auc(is_error, err, steps),
        'random_auc': float(is_error.mean()),
        'pue': float(pue.mean()),
    }


def gating_table(pred: np.ndarray, gt: np.ndarray, uncertainty: np.ndarray,
                 valid: Optional[np.ndarray] = None, *,
                 thresholds: Sequence[float] = GATING_THRESHOLDS,
                 bad_threshold: float = 2.0) -> List[Dict[str, Optional[float]]]:
    """
    Return what ``depth_filtered`` keeps at each ``uncertainty_threshold`` in ``thresholds``.

    :return: rows of ``threshold``, ``kept`` (share with U <= t; NaN never kept), ``bad``
        (rate of errors > ``bad_threshold`` among them) and ``epe`` (None if none kept).
    """
    err, g, u = _errors_and_uncertainty(pred, gt, uncertainty, valid)
    epe_terms = np.where(np.isfinite(err), err, np.abs(g))
    rows: List[Dict[str, Optional[float]]] = []
    for t in thresholds:
        with np.errstate(invalid='ignore'):
            kept = u <= t
        count = int(kept.sum())
        rows.append({
            'threshold': float(t), 'kept': count / u.size,
            'bad': float(np.mean(err[kept] > bad_threshold)) if count else None,
            'epe': float(epe_terms[kept].mean()) if count else None,
        })
    return rows


#: Targets of the error-rate gate that the evaluation reports.
GATE_TARGETS = (0.02, 0.03, 0.05, 0.1)


def reliability_bins(probability: np.ndarray, is_error: np.ndarray,
                     bins: int = 10) -> List[Dict[str, float]]:
    """
    Return ``bins`` equal-mass bins of predicted error ``probability`` against ``is_error``.

    :return: rows of ``count``, mean ``predicted``, ``observed`` rate, ``low``, ``high``.
    :raises ValueError: on mismatched or empty inputs.
    """
    probability = np.asarray(probability, np.float64).ravel()
    is_error = np.asarray(is_error, bool).ravel()
    if probability.shape != is_error.shape or probability.size == 0:
        msg = (f'need as many probabilities as error flags (and some), got '
               f'{probability.size} and {is_error.size}')
        raise ValueError(msg)
    order = np.argsort(probability, kind='stable')
    rows = []
    for chunk in np.array_split(order, min(bins, probability.size)):
        p = probability[chunk]
        rows.append({'count': int(chunk.size), 'predicted': float(p.mean()),
                     'observed': float(is_error[chunk].mean()),
                     'low': float(p[0]), 'high': float(p[-1])})
    return rows


def expected_calibration_error(probability: np.ndarray, is_error: np.ndarray,
                               bins: int = 10) -> float:
    """Return the ECE over equal-mass bins (|predicted - observed| weighted by count)."""
    rows = reliability_bins(probability, is_error, bins)
    total = sum(r['count'] for r in rows)
    return float(sum(r['count'] / total * abs(r['predicted'] - r['observed']) for r in rows))


def risk_coverage(is_error: np.ndarray, score: np.ndarray,
                  steps: int = 50) -> Dict[str, List[float]]:
    """Return ``coverage`` and ``model``/``oracle``/``random`` kept bad rates, lowest U first."""
    is_error = np.asarray(is_error, bool).ravel()
    score = np.nan_to_num(np.asarray(score, np.float64).ravel(), nan=np.inf)
    coverage = np.arange(1, steps + 1) / steps
    counts = np.maximum(1, np.round(coverage * is_error.size)).astype(int)

    def curve(order: np.ndarray) -> List[float]:
        cumulative = np.cumsum(is_error[order])
        return (cumulative[counts - 1] / counts).tolist()

    oracle = np.sort(is_error.astype(np.int8), kind='stable').astype(bool)
    return {'coverage': coverage.tolist(),
            'model': curve(np.argsort(score, kind='stable')),
            'oracle': (np.cumsum(oracle)[counts - 1] / counts).tolist(),
            'random': [float(is_error.mean())] * steps}
