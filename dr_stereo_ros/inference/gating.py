"""Risk-controlled gating: keep the most certain pixels up to a mean error probability."""

from __future__ import annotations

import math

import numpy as np

#: Relative slack of the comparison ``mean <= max_error_rate`` (float32 rounding).
_TOLERANCE = 1e-6


def _check_rate(max_error_rate: float) -> float:
    rate = float(max_error_rate)
    if not 0.0 <= rate <= 1.0:
        msg = f'max_error_rate must be in [0, 1], got {max_error_rate!r}'
        raise ValueError(msg)
    return rate


def error_rate_threshold(uncertainty: np.ndarray, max_error_rate: float) -> float:
    """
    Return the largest uncertainty the error-rate gate keeps, or -inf when none.

    Pixels are kept in order of uncertainty, ties together, while their mean stays
    <= ``max_error_rate`` (in [0, 1], else ValueError); NaN is never kept.
    """
    rate = _check_rate(max_error_rate)
    values = np.asarray(uncertainty, np.float64).ravel()
    values = np.sort(values[~np.isnan(values)])
    if values.size == 0:
        return -math.inf
    # Ends of the runs of equal values: the only places the gate may cut.
    ends = np.flatnonzero(np.append(values[1:] != values[:-1], True))
    totals = np.cumsum(values)[ends]
    counts = ends + 1.0
    # The mean of a sorted prefix never falls, so the admissible cuts are a prefix.
    admissible = totals <= counts * rate * (1.0 + _TOLERANCE) + _TOLERANCE * 1e-3
    last = int(np.count_nonzero(admissible)) - 1
    return -math.inf if last < 0 else float(values[ends[last]])


def error_rate_gate(uncertainty: np.ndarray, max_error_rate: float) -> np.ndarray:
    """Return the bool mask ``uncertainty <= error_rate_threshold(...)``."""
    values = np.asarray(uncertainty)
    threshold = error_rate_threshold(values, max_error_rate)
    with np.errstate(invalid='ignore'):
        return values <= threshold
