"""``StereoProcessor``, the one processing path of node and bag replay, and its settings."""

from __future__ import annotations

from dataclasses import dataclass, field
import enum
import math
import threading
import time
from typing import Any, Dict, FrozenSet, Iterable, Optional, Tuple

import numpy as np

from .errors import InputError, Issue, Reason
from .messages import decode_image, DecodedImage, HeaderData, stereo_calibration
from .topics import ALL_OUTPUTS, Output
from .. import ranges
from ..geometry import depth_from_disparity, points_from_depth, StereoCalibration
from ..inference.uncertainty_map import error_rate_threshold

#: The CameraInfo outputs (the left camera's, restamped): no network needed.
INFO_OUTPUTS: FrozenSet[Output] = frozenset({Output.DEPTH_INFO, Output.DEPTH_FILTERED_INFO})
#: Outputs that need the network to run.
NETWORK_OUTPUTS: FrozenSet[Output] = ALL_OUTPUTS - INFO_OUTPUTS
#: Outputs that need a valid calibration. A DisparityImage without f and T (and with
#: an unknown principal offset) would be read as depth 0 m, so disparity needs one too;
#: stereo_image_proc likewise publishes nothing without both CameraInfos.
CALIBRATED_OUTPUTS: FrozenSet[Output] = frozenset(
    {Output.DISPARITY, Output.DEPTH, Output.DEPTH_FILTERED, Output.POINTS} | INFO_OUTPUTS)


class GateMode(str, enum.Enum):
    """How ``depth_filtered`` gates: on ``uncertainty_threshold`` or ``max_error_rate``."""

    THRESHOLD = 'threshold'
    ERROR_RATE = 'error_rate'


@dataclass(frozen=True)
class ProcessingSettings:
    """
    Settings of :class:`~.processor.StereoProcessor`, all changeable between sets.

    :ivar iterations: GRU updates per pair (0: default); ``downscale``: network input scale.
    :ivar max_disparity: input pixels, larger is invalid (0: the network's range).
    :ivar gate_mode: with ``uncertainty_threshold`` (1 keeps all) or ``max_error_rate``.
    :ivar min_depth: metres, nearer is -Inf; ``max_depth``: farther is +Inf; 0: off.
    :ivar max_memory_mb: MiB per inference; 0: automatic.
    """

    iterations: int = 0
    downscale: float = 1.0
    max_disparity: float = 0.0
    gate_mode: GateMode = GateMode.ERROR_RATE
    uncertainty_threshold: float = 0.5
    max_error_rate: float = 0.03
    min_depth: float = 0.0
    max_depth: float = 0.0
    publish_points: bool = False
    max_memory_mb: int = 0

    def __post_init__(self) -> None:
        """Reject values the processor cannot use, saying which and why."""
        ranges.ITERATIONS.check(self.iterations)
        ranges.DOWNSCALE.check(self.downscale)
        ranges.MAX_DISPARITY.check(self.max_disparity)
        ranges.UNCERTAINTY_THRESHOLD.check(self.uncertainty_threshold)
        if not isinstance(self.gate_mode, GateMode):
            msg = (f'gate_mode must be a GateMode ({", ".join(m.value for m in GateMode)}), '
                   f'got {self.gate_mode!r}')
            raise ValueError(msg)
        ranges.MAX_ERROR_RATE.check(self.max_error_rate)
        ranges.MIN_DEPTH.check(self.min_depth)
        ranges.MAX_DEPTH.check(self.max_depth)
        ranges.MAX_MEMORY_MB.check(self.max_memory_mb)
        if self.max_depth and self.max_depth <= self.min_depth:
            msg = (f'max_depth ({self.max_depth}) must exceed min_depth ({self.min_depth}); '
                   'use 0 for no limit')
            raise ValueError(msg)

    @property
    def depth_limits(self):
        """Return (min_depth, max_depth) with 0 mapped to 'no limit'."""
        return self.min_depth, self.max_depth if self.max_depth > 0 else math.inf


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

    def gate_warning(self, settings: Optional[ProcessingSettings] = None) -> Optional[str]:
        """
        Return why ``depth_filtered`` keeps no pixel at ``settings`` (default: the current).

        :return: a message naming the parameter to change, or None when pixels can pass.
        """
        settings = settings or self._settings
        calibration = getattr(self.estimator, 'calibration', None)
        if calibration is None:
            return None
        floor = calibration.lowest_probability
        if settings.gate_mode is GateMode.ERROR_RATE:
            name, value = 'max_error_rate', settings.max_error_rate
        else:
            name, value = 'uncertainty_threshold', settings.uncertainty_threshold
        if floor <= value:
            return None
        return (f'depth_filtered will keep no pixel: with these weights the calibrated error '
                f'probability is never below {floor:.3f}, and {name} is {value:g}; set {name} '
                f'to {math.ceil(floor * 100 - 1e-6) / 100:g} or more (docs/uncertainty.md)')

    def warm_up(self, height: int, width: int) -> Optional[float]:
        """
        Run one estimate on a generated pair; return its internal downscale (None: no warm_up).

        :raises MemoryError: when that size does not fit the memory budget.
        """
        warm_up = getattr(self.estimator, 'warm_up', None)
        if warm_up is None:
            return None
        with self._lock:
            self._configure_estimator(self._settings)
            return warm_up(height, width).downscale

    def _configure_estimator(self, settings: ProcessingSettings) -> None:
        """Give the estimator the settings' updates, scale and memory budget."""
        self.estimator.iterations = settings.iterations or None
        self.estimator.downscale = settings.downscale
        self.estimator.max_memory_mb = settings.max_memory_mb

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
            self._configure_estimator(settings)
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


# --- the pair the network takes ----------------------------------------------
@dataclass(frozen=True)
class NetworkPair:
    """
    A validated pair for ``estimate``: ``left``, ``right`` (H, W) or (H, W, 3) uint8.

    ``left_invalid``, ``right_invalid``: (H, W) bool non-finite input pixels, or None.
    """

    left: np.ndarray
    right: np.ndarray
    left_invalid: Optional[np.ndarray] = None
    right_invalid: Optional[np.ndarray] = None
    issue: Optional[Issue] = None

    @property
    def shape(self):
        """Return (height, width) of the pair."""
        return self.left.shape[:2]

    def left_rgb(self) -> np.ndarray:
        """Return the left image as (H, W, 3) uint8 RGB (mono replicated)."""
        if self.left.ndim == 2:
            return np.repeat(self.left[..., None], 3, axis=2)
        return self.left


def network_pair(left: DecodedImage, right: DecodedImage) -> NetworkPair:
    """
    Check two decoded images form a pair; return them as uint8 (one scale for both).

    :raises InputError: encoding_mismatch, size_mismatch, empty_image, non_finite_pixels.
    """
    if left.encoding != right.encoding:
        msg = (f'left image is {left.encoding} but right image is {right.encoding}; '
               'both cameras must publish the same encoding')
        raise InputError(Reason.ENCODING_MISMATCH, msg)
    if left.pixels.shape[:2] != right.pixels.shape[:2]:
        (lh, lw), (rh, rw) = left.pixels.shape[:2], right.pixels.shape[:2]
        msg = f'left image is {lw}x{lh} but right image is {rw}x{rh}'
        raise InputError(Reason.SIZE_MISMATCH, msg)
    if left.pixels.size == 0:
        raise InputError(Reason.EMPTY_IMAGE, 'images are empty')
    encoding = left.encoding
    if encoding == '32FC1':
        return _float_pair(left.pixels, right.pixels)
    if encoding == 'mono16':
        peak = max(int(left.pixels.max()), int(right.pixels.max()), 1)
        scale = 255.0 / peak
        return NetworkPair(_to_uint8(left.pixels * scale), _to_uint8(right.pixels * scale))
    return NetworkPair(_to_rgb_or_mono(left.pixels, encoding),
                       _to_rgb_or_mono(right.pixels, encoding))


def _to_rgb_or_mono(pixels: np.ndarray, encoding: str) -> np.ndarray:
    if encoding == 'mono8':
        return pixels
    if encoding in ('bgr8', 'bgra8'):
        return np.ascontiguousarray(pixels[..., 2::-1])
    return np.ascontiguousarray(pixels[..., :3])


def _to_uint8(values: np.ndarray) -> np.ndarray:
    return np.clip(np.rint(values), 0, 255).astype(np.uint8)


def _float_pair(left: np.ndarray, right: np.ndarray) -> NetworkPair:
    left_bad = ~np.isfinite(left)
    right_bad = ~np.isfinite(right)
    for name, bad in (('left', left_bad), ('right', right_bad)):
        if bad.all():
            msg = f'{name} image has no finite pixel (all NaN/Inf)'
            raise InputError(Reason.NON_FINITE_PIXELS, msg)
    finite = np.concatenate([left[~left_bad], right[~right_bad]])
    low, high = float(finite.min()), float(finite.max())
    scale = 255.0 / (high - low) if high > low else 0.0
    left8 = _to_uint8(np.where(left_bad, low, left).astype(np.float64) * scale - low * scale)
    right8 = _to_uint8(np.where(right_bad, low, right).astype(np.float64) * scale
                       - low * scale)
    count_l, count_r = int(left_bad.sum()), int(right_bad.sum())
    if count_l == 0 and count_r == 0:
        return NetworkPair(left8, right8)
    msg = (f'{count_l} left and {count_r} right pixels are NaN/Inf; their disparities '
           'are published as invalid')
    return NetworkPair(left8, right8, left_bad if count_l else None,
                       right_bad if count_r else None,
                       Issue(Reason.NON_FINITE_PIXELS, msg))


# --- depth gating and point colours ----------------------------------------
def gate_by_uncertainty(depth: np.ndarray, uncertainty: np.ndarray,
                        threshold: float) -> np.ndarray:
    """Return a copy of ``depth``: NaN where uncertainty > ``threshold`` or non-finite."""
    if depth.shape != uncertainty.shape:
        msg = f'depth {depth.shape} and uncertainty {uncertainty.shape} differ in shape'
        raise ValueError(msg)
    with np.errstate(invalid='ignore'):
        keep = uncertainty <= threshold
    return np.where(keep, depth, np.float32(np.nan)).astype(np.float32)


def pack_rgb(rgb: np.ndarray) -> np.ndarray:
    """Pack (H, W, 3) uint8 RGB into PCL's float32 'rgb' field (0x00RRGGBB bits)."""
    rgb = rgb.astype(np.uint32)
    packed = (rgb[..., 0] << 16) | (rgb[..., 1] << 8) | rgb[..., 2]
    return packed.astype(np.uint32).view(np.float32)
