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
    Which network to load and where; a change needs a reload.

    :ivar checkpoint: a checkpoint file; empty: the bundled weights.
    :ivar device: 'auto', 'cpu', 'cuda' or 'cuda:N'; ``backend``: torch, onnxruntime, openvino.
    :ivar precision: a :class:`~dr_stereo_ros.inference.devices.Precision` or its name.
    :raises ValueError: for an unknown precision, device or backend name.
    """

    checkpoint: str = ''
    device: str = 'auto'
    precision: Precision = Precision.AUTO
    backend: str = 'torch'

    def __post_init__(self) -> None:
        """Parse the precision; check the device and backend names (not availability)."""
        object.__setattr__(self, 'precision', Precision.parse(self.precision))
        object.__setattr__(self, 'device', str(DeviceChoice.parse(self.device)))
        if self.backend not in BACKENDS:
            msg = f'backend must be one of {BACKENDS}, got {self.backend!r}'
            raise ValueError(msg)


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
