"""The uncertainty map, from the UEC's U to P(|e| > 2 px), and the error-rate gate on it."""

from __future__ import annotations

from dataclasses import dataclass, field
import math
from typing import Any, Dict, Mapping, Optional, Sequence, Tuple

import numpy as np

METADATA_KEY = 'uncertainty_calibration'
CALIBRATION_FORMAT = 'dr_stereo_ros/uncertainty_calibration'
CALIBRATION_VERSION = 1
#: Most knots a map may have (keeps the metadata small and the lookup cheap).
MAX_KNOTS = 64


class CalibrationError(ValueError):
    """A stored uncertainty calibration is malformed (says which field and why)."""


@dataclass(frozen=True)
class UncertaintyCalibration:
    """
    Monotone piecewise-linear map from raw U to P(|error| > ``error_threshold_px``).

    :ivar u: knot positions, strictly increasing from 0 to 1.
    :ivar p: knot values in [0, 1], non-decreasing.
    :raises CalibrationError: for bad knots or threshold.
    """

    u: Tuple[float, ...]
    p: Tuple[float, ...]
    error_threshold_px: float = 2.0
    fitted_on: Mapping[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        """Check the knots; raise :class:`CalibrationError` saying what is wrong."""
        u = np.asarray(self.u, np.float64)
        p = np.asarray(self.p, np.float64)
        if u.ndim != 1 or p.shape != u.shape or not 2 <= u.size <= MAX_KNOTS:
            msg = (f'calibration needs 2 to {MAX_KNOTS} knots with as many u as p values, '
                   f'got {u.size} u and {p.size} p')
            raise CalibrationError(msg)
        if not (np.all(np.isfinite(u)) and np.all(np.isfinite(p))):
            msg = 'calibration knots must be finite numbers'
            raise CalibrationError(msg)
        if u[0] != 0.0 or u[-1] != 1.0 or np.any(np.diff(u) <= 0):
            msg = f'calibration u must rise strictly from 0 to 1, got {u.tolist()}'
            raise CalibrationError(msg)
        if p[0] < 0.0 or p[-1] > 1.0 or np.any(np.diff(p) < 0):
            msg = f'calibration p must be non-decreasing within [0, 1], got {p.tolist()}'
            raise CalibrationError(msg)
        if not (np.isfinite(self.error_threshold_px) and self.error_threshold_px > 0):
            msg = f'error_threshold_px must be > 0, got {self.error_threshold_px}'
            raise CalibrationError(msg)
        object.__setattr__(self, 'u', tuple(float(v) for v in u))
        object.__setattr__(self, 'p', tuple(float(v) for v in p))
        object.__setattr__(self, 'fitted_on', dict(self.fitted_on))

    def __call__(self, uncertainty: np.ndarray) -> np.ndarray:
        """Return the calibrated probability (float32, same shape; NaN stays NaN)."""
        values = np.asarray(uncertainty, np.float32)
        out = np.interp(np.clip(values, 0.0, 1.0), self.u, self.p).astype(np.float32)
        out[np.isnan(values)] = np.nan
        return out

    @property
    def lowest_probability(self) -> float:
        """Return the smallest probability the map gives (its value at U = 0)."""
        return self.p[0]

    def describe(self) -> str:
        """Return a short phrase naming the map, for the estimator's one-line summary."""
        method = self.fitted_on.get('method', 'fitted')
        return (f'uncertainty calibrated to P(|e| > {self.error_threshold_px:g} px) '
                f'({method}, {len(self.u)} knots)')

    def to_dict(self) -> Dict[str, Any]:
        """Return the metadata entry (plain types, JSON- and torch.load-safe)."""
        return {'format': CALIBRATION_FORMAT, 'version': CALIBRATION_VERSION,
                'error_threshold_px': float(self.error_threshold_px),
                'u': list(self.u), 'p': list(self.p), 'fitted_on': dict(self.fitted_on)}

    @classmethod
    def from_dict(cls, data: Mapping[str, Any]) -> 'UncertaintyCalibration':
        """Read a :meth:`to_dict` entry; CalibrationError if malformed or of another version."""
        if not isinstance(data, Mapping) or data.get('format') != CALIBRATION_FORMAT:
            msg = (f'{METADATA_KEY} is not a {CALIBRATION_FORMAT} entry; refit it with '
                   'dr-stereo-calibrate')
            raise CalibrationError(msg)
        if data.get('version') != CALIBRATION_VERSION:
            msg = (f'unsupported {METADATA_KEY} version {data.get("version")!r} (this '
                   f'package reads version {CALIBRATION_VERSION}); refit it with '
                   'dr-stereo-calibrate')
            raise CalibrationError(msg)
        try:
            return cls(u=tuple(data['u']), p=tuple(data['p']),
                       error_threshold_px=float(data.get('error_threshold_px', 2.0)),
                       fitted_on=dict(data.get('fitted_on') or {}))
        except (KeyError, TypeError) as exc:
            msg = f'{METADATA_KEY} is incomplete or of the wrong type: {exc!r}'
            raise CalibrationError(msg) from exc

    @classmethod
    def from_metadata(cls, metadata: Mapping[str, Any]) -> Optional['UncertaintyCalibration']:
        """Return the map stored in checkpoint ``metadata``, or None when it has none."""
        entry = metadata.get(METADATA_KEY)
        return None if entry is None else cls.from_dict(entry)


def knots_from_points(u: Sequence[float], p: Sequence[float],
                      max_knots: int = MAX_KNOTS) -> Tuple[Tuple[float, ...], Tuple[float, ...]]:
    """Return (u, p): a monotone curve thinned to at most ``max_knots`` knots, with u 0 and 1."""
    u = np.asarray(u, np.float64)
    p = np.asarray(p, np.float64)
    if u[0] > 0.0:
        u, p = np.concatenate(([0.0], u)), np.concatenate(([p[0]], p))
    if u[-1] < 1.0:
        u, p = np.concatenate((u, [1.0])), np.concatenate((p, [p[-1]]))
    if u.size <= max_knots:
        return tuple(u.tolist()), tuple(p.tolist())
    # Arc length in (u, p) picks knots where either coordinate moves.
    arc = np.concatenate(([0.0], np.cumsum(np.hypot(np.diff(u), np.diff(p)))))
    targets = np.linspace(0.0, arc[-1], max_knots)
    index = np.unique(np.clip(np.searchsorted(arc, targets), 0, u.size - 1))
    index = np.unique(np.concatenate(([0], index, [u.size - 1])))
    return tuple(u[index].tolist()), tuple(p[index].tolist())


# --- the error-rate gate --------------------------------------------------------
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
