"""Sparsification of an error rate by a score: the uncertainty AUC's one definition."""

from __future__ import annotations

from typing import Tuple

import numpy as np


def sparsification_curve(is_error: np.ndarray, score: np.ndarray,
                         steps: int = 20) -> Tuple[np.ndarray, np.ndarray]:
    """
    Return (fractions, error_rates): the error rate left after removing top-``score`` pixels.

    Point ``k`` removes the fraction ``k / steps``; ties go in expected random order, NaN
    first. ValueError on empty or mismatched inputs or ``steps < 1``.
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
    """Return the mean of :func:`sparsification_curve`; ValueError as it."""
    return float(sparsification_curve(is_error, score, steps)[1].mean())
