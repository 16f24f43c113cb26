"""
Sparsification of an error rate by a score: the uncertainty AUC's one definition.

Removing the pixels a score ranks highest first and watching the error rate of the
rest measures how well the score ranks errors. Training's validation (choosing an
uncertainty head's checkpoint) and the evaluation both use these; the module imports
nothing of the package, so every layer may.
"""

from __future__ import annotations

from typing import Tuple

import numpy as np


def sparsification_curve(is_error: np.ndarray, score: np.ndarray,
                         steps: int = 20) -> Tuple[np.ndarray, np.ndarray]:
    """
    Return the error rate left after removing pixels in order of decreasing score.

    Point ``k`` removes the fraction ``k / steps`` (k = 0 .. steps-1) of the pixels
    with the highest ``score`` and reports the error rate of the rest. Pixels with
    equal scores are removed in random order, in expectation (so a constant score
    gives a flat curve at the overall error rate). NaN scores rank highest.

    :param is_error: (N,) bool, which pixels are errors.
    :param score: (N,) removal priority (an uncertainty, or the true error for the
        oracle).
    :param steps: number of curve points.
    :return: (fractions, error_rates), both of shape (steps,).
    :raises ValueError: on empty or mismatched inputs or ``steps < 1``.
    """
    is_error = np.asarray(is_error, bool).ravel()
    score = np.asarray(score, np.float64).ravel()
    if is_error.size == 0 or is_error.shape != score.shape:
        msg = f'need equal, non-empty inputs, got {is_error.shape} and {score.shape}'
        raise ValueError(msg)
    if steps < 1:
        msg = f'steps must be >= 1, got {steps}'
        raise ValueError(msg)
    score = np.where(np.isnan(score), np.inf, score)
    order = np.argsort(-score, kind='stable')
    sorted_score = score[order]
    sorted_err = is_error[order].astype(np.float64)
    n = is_error.size
    # Cumulative errors at the end of each group of equal scores; linear in between.
    ends = np.flatnonzero(np.append(sorted_score[1:] != sorted_score[:-1], True)) + 1
    cum = np.cumsum(sorted_err)[ends - 1]
    removed_counts = np.concatenate([[0], ends]).astype(np.float64)
    removed_errors = np.concatenate([[0.0], cum])
    fractions = np.arange(steps, dtype=np.float64) / steps
    k = np.floor(fractions * n)
    errors_removed = np.interp(k, removed_counts, removed_errors)
    rates = (sorted_err.sum() - errors_removed) / (n - k)
    return fractions, np.clip(rates, 0.0, 1.0)


def sparsification_auc(is_error: np.ndarray, score: np.ndarray, steps: int = 20) -> float:
    """
    Return the normalised area under :func:`sparsification_curve` (its mean).

    A random ordering gives the overall error rate; the oracle gives the minimum.

    :param is_error: (N,) bool, which pixels are errors.
    :param score: (N,) removal priority.
    :param steps: number of curve points.
    :raises ValueError: on empty or mismatched inputs.
    """
    return float(sparsification_curve(is_error, score, steps)[1].mean())
