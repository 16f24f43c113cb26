"""
Risk-controlled gating: keep the most certain pixels up to a mean error probability.

With a calibrated uncertainty (P(|e| > 2 px) per pixel) the mean over a set of
pixels is that set's expected bad-2 rate. :func:`error_rate_gate` keeps the largest
set of most-certain pixels whose mean stays at or below ``max_error_rate``, per
frame; :func:`error_rate_threshold` is the uncertainty cut it amounts to.
"""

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

    Pixels sorted by uncertainty are kept while the mean of the kept ones stays
    <= ``max_error_rate``. Pixels with equal uncertainty are kept or dropped together
    (a cut through a tie would keep an arbitrary half), so the kept set is exactly
    ``uncertainty <= threshold``. NaN pixels are never kept and do not count.

    :param uncertainty: calibrated error probabilities in [0, 1], any shape.
    :param max_error_rate: the largest allowed mean, in [0, 1]; 0 keeps only pixels of
        probability 0, 1 keeps every non-NaN pixel.
    :raises ValueError: for a rate outside [0, 1].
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
    """
    Return the bool mask of the pixels the error-rate gate keeps.

    The largest set of most-certain pixels whose mean calibrated error probability is
    at most ``max_error_rate`` (see :func:`error_rate_threshold` for ties and NaN).

    :param uncertainty: calibrated error probabilities in [0, 1], e.g. one (H, W)
        frame.
    :param max_error_rate: the largest allowed mean, in [0, 1].
    :raises ValueError: for a rate outside [0, 1].
    """
    values = np.asarray(uncertainty)
    threshold = error_rate_threshold(values, max_error_rate)
    with np.errstate(invalid='ignore'):
        return values <= threshold
