"""
``StereoProcessor``: the one processing path of the live node and of bag replay.

It takes one synchronised set (left image, right image, left and right
CameraInfo) as message-like objects, runs the network and derives disparity,
uncertainty, depth, gated depth and points as numpy arrays. Building messages
from the result is :mod:`.messages`' job.
"""

from __future__ import annotations

from dataclasses import dataclass, field
import threading
import time
from typing import Any, Dict, FrozenSet, Iterable, Optional, Tuple

import numpy as np

from .camera import stereo_calibration
from .depth import gate_by_uncertainty, pack_rgb
from .errors import InputError, Issue, Reason
from .image_codec import decode_image
from .network_input import network_pair, NetworkPair
from .settings import GateMode, ProcessingSettings
from .stamps import stamp_to_ns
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
class HeaderData:
    """
    The parts of a std_msgs/Header the outputs copy from the left image.

    :ivar sec: stamp seconds.
    :ivar nanosec: stamp nanoseconds.
    :ivar frame_id: the left camera's optical frame.
    """

    sec: int
    nanosec: int
    frame_id: str

    @classmethod
    def from_message(cls, header: Any) -> 'HeaderData':
        """Copy the stamp and frame of a Header-like object."""
        return cls(int(header.stamp.sec), int(header.stamp.nanosec), str(header.frame_id))

    @property
    def stamp_ns(self) -> int:
        """Return the stamp in nanoseconds."""
        return stamp_to_ns(self)


@dataclass(frozen=True)
class ProcessingResult:
    """
    Everything derived from one set, at the input resolution.

    Arrays are None for outputs that were not requested or were skipped.

    :ivar header: stamp and frame of the left image (every output's header).
    :ivar image_size: (height, width).
    :ivar requested: the outputs that were asked for (after ``publish_points``).
    :ivar disparity: (H, W) float32 in stereo_msgs/DisparityImage's convention,
        d = x_l - x_r - (cx_l - cx_r) (so Z = f*B/d), NaN where invalid (a raw
        disparity below 0 or below cx_l - cx_r, i.e. d < 0, is a failed match); None
        without a valid calibration.
    :ivar uncertainty: (H, W) float32 in [0, 1]; 1 where the disparity is invalid and
        where the match falls left of the right image (never measured).
    :ivar depth: (H, W) float32 metres with REP 117 NaN/+Inf/-Inf.
    :ivar depth_filtered: ``depth`` with NaN where the gate drops the pixel
        (uncertainty > ``gate_threshold``).
    :ivar points: (H, W, 3) float32 XYZ of ``depth_filtered``, NaN where invalid.
    :ivar colors: (H, W) float32 packed RGB of the left image for ``points``.
    :ivar left_info: the input left CameraInfo when ``depth/camera_info`` was
        requested.
    :ivar calibration: the checked calibration, None when unusable.
    :ivar focal_length: f for DisparityImage (0 without calibration).
    :ivar baseline: t for DisparityImage (0 without calibration).
    :ivar min_disparity: smallest valid value of ``disparity``.
    :ivar max_disparity: largest valid value of ``disparity``.
    :ivar delta_d: smallest disparity increment (float32 spacing at the maximum).
    :ivar valid_window: (x_offset, y_offset, width, height) of potentially valid
        disparities: the whole image (the network estimates every pixel; invalid
        ones are NaN).
    :ivar gate_threshold: the uncertainty cut of ``depth_filtered``: the
        ``uncertainty_threshold``, or the one the error-rate gate chose for this frame
        (-inf when it keeps nothing); NaN when the gate did not run.
    :ivar kept_fraction: the fraction of pixels the gate kept (NaN when it did not run).
    :ivar issues: non-fatal problems of this set (each one a diagnostics count).
    :ivar skipped: requested outputs that could not be produced, with why.
    :ivar timings: milliseconds: 'decode', 'network', 'depth', 'total'.
    :ivar internal_downscale: the factor the network ran at (NaN when it did not
        run); below ``requested_downscale`` where the memory budget lowered it.
    :ivar requested_downscale: the settings' ``downscale``.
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
    Process synchronised stereo sets with a :class:`StereoEstimator`.

    Thread-safe for one processing thread plus any number of threads replacing
    :attr:`settings` (a new settings object applies from the next set).

    :param estimator: a :class:`~dr_stereo_ros.inference.StereoEstimator` (or any
        object with ``estimate(left, right)``, settable ``iterations`` and
        ``downscale`` and ``config.max_disp``).
    :param settings: the initial :class:`ProcessingSettings`.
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
        """
        Return the effective largest valid x_l - x_r in input pixels.

        The user's ``max_disparity``, else the network's ``max_disp`` over the
        ``downscale`` it ran at (default: the settings').
        """
        settings = settings or self._settings
        if settings.max_disparity > 0:
            return float(settings.max_disparity)
        return float(self.estimator.config.max_disp) / (downscale or settings.downscale)

    def warm_up(self, height: int, width: int) -> Optional[float]:
        """
        Prepare the network for ``height x width`` pairs at the current settings.

        Runs one estimate on a generated pair (the estimator's ``warm_up``), so the
        first real pair of that size is not slowed by graph tracing. Returns the
        internal downscale it ran at; None for an estimator without ``warm_up``.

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
        Process one set.

        :param left: left sensor_msgs/Image or CompressedImage (message-like).
        :param right: right image, same type.
        :param left_info: left CameraInfo or None (disparity and depth outputs are then
            skipped; the network runs only if uncertainty is wanted).
        :param right_info: right CameraInfo or None.
        :param outputs: which :class:`Output` to compute; ``points2`` also needs
            ``settings.publish_points``. The network runs only when an output needs it.
        :return: the arrays and per-output status.
        :raises InputError: when the images cannot be used at all (nothing to publish).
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
    """
    Return the uncertainty cut of ``depth_filtered`` for one frame.

    ``threshold`` mode: ``settings.uncertainty_threshold``. ``error_rate`` mode: the
    cut of :func:`~dr_stereo_ros.inference.error_rate_threshold` at
    ``settings.max_error_rate`` over the frame's uncertainty, in which unmeasurable
    pixels count with uncertainty 1 (-inf when nothing can be kept).
    """
    if settings.gate_mode is GateMode.THRESHOLD:
        return float(settings.uncertainty_threshold)
    return error_rate_threshold(uncertainty, settings.max_error_rate)


def _mask_invalid(disparity: np.ndarray, uncertainty: np.ndarray, pair: NetworkPair,
                  min_raw: float, max_raw: float) -> Tuple[np.ndarray, np.ndarray]:
    """
    Mark what the network could not have measured.

    Invalid disparities become NaN with uncertainty 1: outside ``[min_raw, max_raw]``
    (below the search range's 0, or below cx_l - cx_r: beyond infinity, no match at
    all) or landing on bad input pixels. A pixel whose match falls left of the right
    image keeps the network's (extrapolated) disparity but gets uncertainty 1, so the
    gated outputs drop it (at any ``uncertainty_threshold`` below 1).
    """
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
