"""Frozen settings of the model and of the processing core."""

from __future__ import annotations

from dataclasses import dataclass
import enum
import math

from .. import ranges
from ..inference.backends import BACKENDS
from ..inference.devices import DeviceChoice, Precision


@dataclass(frozen=True)
class ModelSettings:
    """
    Which network to load and where; changing any of these needs a reload.

    :ivar checkpoint: a checkpoint file; empty = the bundled weights (a randomly
        initialised lite network, with a loud warning, when there are none).
    :ivar device: 'auto', 'cpu', 'cuda' or 'cuda:N'.
    :ivar precision: a :class:`~dr_stereo_ros.inference.devices.Precision` (its name is
        accepted and parsed): auto, fp32, bf16, fp16 (CUDA only) or int8 (backend
        openvino only).
    :ivar backend: 'torch', 'onnxruntime' or 'openvino'
        (:class:`~dr_stereo_ros.inference.backends.Backend`).
    """

    checkpoint: str = ''
    device: str = 'auto'
    precision: Precision = Precision.AUTO
    backend: str = 'torch'

    def __post_init__(self) -> None:
        """
        Parse the precision into a :class:`Precision`, check the device and backend names.

        Whether the device exists is checked when loading.
        """
        object.__setattr__(self, 'precision', Precision.parse(self.precision))
        object.__setattr__(self, 'device', str(DeviceChoice.parse(self.device)))
        if self.backend not in BACKENDS:
            msg = f'backend must be one of {BACKENDS}, got {self.backend!r}'
            raise ValueError(msg)


class GateMode(str, enum.Enum):
    """
    How ``depth_filtered`` (and ``points2``) choose the pixels they keep.

    ``THRESHOLD`` keeps pixels whose uncertainty is at most ``uncertainty_threshold``;
    ``ERROR_RATE`` keeps, per frame, the most certain pixels whose mean uncertainty
    (a calibrated error probability) is at most ``max_error_rate``
    (:func:`~dr_stereo_ros.inference.error_rate_gate`).
    """

    THRESHOLD = 'threshold'
    ERROR_RATE = 'error_rate'


@dataclass(frozen=True)
class ProcessingSettings:
    """
    Settings of :class:`~.processor.StereoProcessor`, all changeable between sets.

    :ivar iterations: GRU updates per pair; 0 = the network's default
        (``valid_iters`` of its config).
    :ivar downscale: the network runs on images resized by this factor in
        :data:`~dr_stereo_ros.ranges.DOWNSCALE`; outputs stay at input resolution.
    :ivar max_disparity: disparities (x_l - x_r, input pixels) above this are
        invalid; 0 = the network's range, ``max_disp / downscale``.
    :ivar gate_mode: how ``depth_filtered`` gates (:class:`GateMode`).
    :ivar uncertainty_threshold: in ``threshold`` mode, ``depth_filtered`` is NaN where
        the uncertainty exceeds this (1 keeps every pixel).
    :ivar max_error_rate: in ``error_rate`` mode, the largest mean error probability
        (expected bad-2 rate) of the pixels ``depth_filtered`` keeps.
    :ivar min_depth: metres; closer depths become -Inf (REP 117); 0 disables.
    :ivar max_depth: metres; farther depths become +Inf (REP 117); 0 disables.
    :ivar publish_points: whether the ``points2`` cloud is produced.
    :ivar max_memory_mb: MiB one inference may use; 0 = automatic (a quarter of the
        memory available at start, at most 3 GiB). A larger pair runs at a lower
        internal resolution (see :mod:`~dr_stereo_ros.inference.memory`).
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
