"""``StereoProcessor``: the one processing path of the node and bag replay (numpy out)."""

from __future__ import annotations

from dataclasses import dataclass, field
import threading
import time
from typing import Any, Dict, FrozenSet, Iterable, Optional, Tuple

import numpy as np

from .depth import gate_by_uncertainty, pack_rgb
from .errors import InputError, Issue, Reason
from .messages import decode_image, HeaderData, stereo_calibration
from .network_input import network_pair, NetworkPair
from .settings import GateMode, ProcessingSettings
from .topics import ALL_OUTPUTS, Output
from ..geometry import depth_from_disparity, points_from_depth, StereoCalibration
from ..inference.gating import error_rate_threshold


#: The CameraInfo outputs (the left camera's, restamped): no network needed.
INFO_OUTPUTS: FrozenSet[Output] = frozenset({Output.DEPTH_INFO, Output.DEPTH_FILTERED_INFO})
#: Outputs that need the network to run.
NETWORK_OUTPUTS: FrozenSet[Output] = ALL_OUTPUTS - INFO_OUTPUTS
#: Outputs that need a valid calibration. A DisparityImage without f and T (and with
#: an unknown principal offset) would be read as depth 0 m, so disparity needs one too;
#: stereo_image_proc likewise publishes nothing without both CameraInfos.
CALIBRATED_OUTPUTS: FrozenSet[Output] = frozenset(
    {Output.DISPARITY, Output.DEPTH, Output.DEPTH_FILTERED, Output.POINTS} | INFO_OUTPUTS)


@dataclass(frozen=True)
class ProcessingResult:
    """
    Everything derived from one set, at input resolution; None for outputs not produced.

    :ivar disparity: (H, W) float32, d = x_l - x_r - (cx_l - cx_r), NaN where invalid.
    :ivar uncertainty: (H, W) float32 in [0, 1]; 1 where invalid or never measured.
    :ivar depth: (H, W) float32 metres, REP 117; ``depth_filtered``: the gated depth.
    :ivar points: (H, W, 3) float32 XYZ; ``colors``: (H, W) packed RGB.
    :ivar gate_threshold: the cut used (-inf: none kept, NaN: no gate); ``kept_fraction``.
    :ivar focal_length: DisparityImage ``f``, ``baseline`` its ``t`` (0: no calibration).
    :ivar skipped: {output: reason} requested but not produced.
    :ivar timings: ms: 'decode', 'network', 'depth', 'total'.
    :ivar internal_downscale: the network's factor (NaN: not run).
    """

    header: HeaderData
    image_size: Tuple[int, int]
    requested: FrozenSet[Output] = ALL_OUTPUTS
    disparity: Optional[np.ndarray] = None
    uncertainty: Optional[np.ndarray] = None
    depth: Optional[np.ndarray] = None
    depth_filtered: Optional[np.ndarray] = None
    points: Optional[np.ndarray] = None
    colors: Optional[np.ndarray] = None
    left_info: Any = None
    calibration: Optional[StereoCalibration] = None
    focal_length: float = 0.0
    baseline: float = 0.0
    min_disparity: float = 0.0
    max_disparity: float = 0.0
    delta_d: float = 0.0
    valid_window: Tuple[int, int, int, int] = (0, 0, 0, 0)
    gate_threshold: float = float('nan')
    kept_fraction: float = float('nan')
    issues: Tuple[Issue, ...] = ()
    skipped: Dict[Output, Reason] = field(default_factory=dict)
    timings: Dict[str, float] = field(default_factory=dict)
    internal_downscale: float = float('nan')
    requested_downscale: float = 1.0

    @property
    def downscaled_for_memory(self) -> bool:
        """Return True when the memory budget lowered the network's resolution."""
        return self.internal_downscale < self.requested_downscale

    @property
    def outputs(self) -> FrozenSet[Output]:
        """Return the outputs this result holds."""
        info = self.left_info is not None and self.calibration is not None
        present = {
            Output.DISPARITY: self.disparity is not None,
            Output.UNCERTAINTY: self.uncertainty is not None,
            Output.DEPTH: self.depth is not None,
            Output.DEPTH_INFO: info and Output.DEPTH_INFO in self.requested,
            Output.DEPTH_FILTERED: self.depth_filtered is not None,
            Output.DEPTH_FILTERED_INFO: info and Output.DEPTH_FILTERED_INFO in self.requested,
            Output.POINTS: self.points is not None,
        }
        return frozenset(out for out, ok in present.items() if ok)


class StereoProcessor:
    """
    Process synchronised sets with an estimator (``estimate``, ``iterations``, ``downscale``).

    Thread-safe for one processing thread plus threads replacing :attr:`settings`.
    """

    def __init__(self, estimator: Any, settings: Optional[ProcessingSettings] = None) -> None:
        """Keep the estimator; settings default to :class:`ProcessingSettings`()."""
        self.estimator = estimator
        self._lock = threading.Lock()
        self._settings = settings or ProcessingSettings()

    @property
    def settings(self) -> ProcessingSettings:
        """Return the settings used for the next set."""
        return self._settings

    @settings.setter
    def settings(self, value: ProcessingSettings) -> None:
        if not isinstance(value, ProcessingSettings):
            msg = f'settings must be ProcessingSettings, got {type(value).__name__}'
            raise TypeError(msg)
        self._settings = value

    def max_disparity(self, settings: Optional[ProcessingSettings] = None,
                      downscale: Optional[float] = None) -> float:
        """Return the largest valid x_l - x_r in input pixels (default: at the settings')."""
        settings = settings or self._settings
        if settings.max_disparity > 0:
            return float(settings.max_disparity)
        return float(self.estimator.config.max_disp) / (downscale or settings.downscale)

    def warm_up(self, height: int, width: int) -> Optional[float]:
        """
        Run one estimate on a generated pair; return its internal downscale (None: no warm_up).

        :raises MemoryError: when that size does not fit the memory budget.
        """
        warm_up = getattr(self.estimator, 'warm_up', None)
        if warm_up is None:
            return None
        with self._lock:
            settings = self._settings
            self.estimator.iterations = settings.iterations or None
            self.estimator.downscale = settings.downscale
            self.estimator.max_memory_mb = settings.max_memory_mb
            return warm_up(height, width).downscale

    def process_set(self, synced: Any, *,
                    outputs: Iterable[Output] = ALL_OUTPUTS) -> ProcessingResult:
        """Process a :class:`~.sync.SyncedSet` (see :meth:`process`)."""
        return self.process(synced.left, synced.right, synced.left_info, synced.right_info,
                            outputs=outputs)

    def process(self, left: Any, right: Any, left_info: Any = None, right_info: Any = None,
                *, outputs: Iterable[Output] = ALL_OUTPUTS) -> ProcessingResult:
        """
        Process one set; without CameraInfos only uncertainty can come.

        :param outputs: which :class:`Output` to compute (``points2`` needs ``publish_points``).
        :raises InputError: when the images cannot be used at all.
        """
        with self._lock:
            return self._process(left, right, left_info, right_info, frozenset(outputs))

    def _process(self, left, right, left_info, right_info, wanted) -> ProcessingResult:
        settings = self._settings
        if not settings.publish_points:
            wanted = wanted - {Output.POINTS}
        t0 = time.perf_counter()
        header = HeaderData.from_message(left.header)
        pair = network_pair(decode_image(left), decode_image(right))
        height, width = pair.shape
        issues = [] if pair.issue is None else [pair.issue]
        calibration, skipped = None, {}
        try:
            calibration = stereo_calibration(left_info, right_info, (height, width))
        except InputError as exc:
            issues.append(Issue.from_error(exc))
            skipped = {out: exc.reason for out in wanted & CALIBRATED_OUTPUTS}
        offset = calibration.principal_offset if calibration else 0.0
        values: Dict[str, Any] = {
            'header': header, 'image_size': (height, width), 'requested': wanted,
            'left_info': left_info if wanted & INFO_OUTPUTS else None,
            'calibration': calibration, 'valid_window': (0, 0, width, height),
            'focal_length': calibration.fx if calibration else 0.0,
            'baseline': calibration.baseline if calibration else 0.0,
            'requested_downscale': settings.downscale,
        }
        t1 = time.perf_counter()
        timings = {'decode': 1e3 * (t1 - t0), 'network': 0.0, 'depth': 0.0}
        producible = wanted if calibration is not None else wanted - CALIBRATED_OUTPUTS
        estimate = None
        if producible & NETWORK_OUTPUTS:
            self.estimator.iterations = settings.iterations or None
            self.estimator.downscale = settings.downscale
            self.estimator.max_memory_mb = settings.max_memory_mb
            try:
                estimate = self.estimator.estimate(pair.left, pair.right)
            except MemoryError as exc:
                raise InputError(Reason.TOO_LARGE_FOR_MEMORY, str(exc)) from None
            values['internal_downscale'] = estimate.downscale
        max_raw = self.max_disparity(settings, estimate.downscale if estimate else None)
        # Valid raw disparities: inside the search range and not beyond infinity.
        min_raw = max(0.0, offset)
        largest = max(abs(max_raw - offset), abs(offset))
        values.update({'min_disparity': min_raw - offset, 'max_disparity': max_raw - offset,
                       'delta_d': float(np.spacing(np.float32(largest)))})
        if estimate is not None:
            t2 = time.perf_counter()
            raw, uncertainty = _mask_invalid(estimate.disparity, estimate.uncertainty, pair,
                                             min_raw, max_raw)
            if Output.DISPARITY in wanted and calibration is not None:
                values['disparity'] = (raw - np.float32(offset)).astype(np.float32)
            if Output.UNCERTAINTY in wanted:
                values['uncertainty'] = uncertainty
            if calibration is not None:
                values.update(self._depth_outputs(raw, uncertainty, calibration, settings,
                                                  wanted, pair))
            timings['network'] = 1e3 * (t2 - t1)
            timings['depth'] = 1e3 * (time.perf_counter() - t2)
        timings['total'] = 1e3 * (time.perf_counter() - t0)
        return ProcessingResult(issues=tuple(issues), skipped=skipped, timings=timings,
                                **values)

    @staticmethod
    def _depth_outputs(raw: np.ndarray, uncertainty: np.ndarray,
                       calibration: StereoCalibration, settings: ProcessingSettings,
                       wanted: FrozenSet[Output], pair: NetworkPair) -> Dict[str, Any]:
        values: Dict[str, Any] = {}
        if not wanted & {Output.DEPTH, Output.DEPTH_FILTERED, Output.POINTS}:
            return values
        min_depth, max_depth = settings.depth_limits
        depth = depth_from_disparity(raw, calibration.fx, calibration.baseline,
                                     principal_offset=calibration.principal_offset,
                                     min_depth=min_depth, max_depth=max_depth)
        if Output.DEPTH in wanted:
            values['depth'] = depth
        if not wanted & {Output.DEPTH_FILTERED, Output.POINTS}:
            return values
        threshold = gate_threshold(uncertainty, settings)
        filtered = gate_by_uncertainty(depth, uncertainty, threshold)
        with np.errstate(invalid='ignore'):
            values['kept_fraction'] = float(np.mean(uncertainty <= threshold))
        values['gate_threshold'] = threshold
        if Output.DEPTH_FILTERED in wanted:
            values['depth_filtered'] = filtered
        if Output.POINTS in wanted:
            values['points'] = points_from_depth(filtered, calibration.fx, calibration.fy,
                                                 calibration.cx_left, calibration.cy)
            values['colors'] = pack_rgb(pair.left_rgb())
        return values


def gate_threshold(uncertainty: np.ndarray, settings: ProcessingSettings) -> float:
    """Return the frame's uncertainty cut for ``depth_filtered`` (-inf: keep nothing)."""
    if settings.gate_mode is GateMode.THRESHOLD:
        return float(settings.uncertainty_threshold)
    return error_rate_threshold(uncertainty, settings.max_error_rate)


def _mask_invalid(disparity: np.ndarray, uncertainty: np.ndarray, pair: NetworkPair,
                  min_raw: float, max_raw: float) -> Tuple[np.ndarray, np.ndarray]:
    """Set NaN disparity and uncertainty 1 where unmeasurable, uncertainty 1 off-image."""
    raw = disparity.astype(np.float32, copy=True)
    with np.errstate(invalid='ignore'):
        invalid = ~np.isfinite(raw) | (raw < min_raw) | (raw > max_raw)
    if pair.left_invalid is not None:
        invalid |= pair.left_invalid
    rows, cols = np.indices(raw.shape)
    match = np.rint(cols - np.where(invalid, np.float32(0), raw)).astype(np.int64)
    inside = (match >= 0) & (match < raw.shape[1])
    if pair.right_invalid is not None:
        hit = np.zeros(raw.shape, dtype=bool)
        hit[inside] = pair.right_invalid[rows[inside], match[inside]]
        invalid |= hit
    raw[invalid] = np.nan
    unc = np.where(invalid | ~inside, np.float32(1.0), uncertainty).astype(np.float32)
    return raw, unc
