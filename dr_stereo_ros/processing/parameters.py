"""The node's parameters, ROS-free: names, defaults, ranges; shared by node and replay."""

from __future__ import annotations

from dataclasses import dataclass, field
import math
from pathlib import Path
from typing import Any, Dict, Mapping, Optional, Tuple, Union

import yaml

from .loading import ModelSettings
from .processor import GateMode, ProcessingSettings
from .sync import SyncSettings
from .. import ranges
from ..inference.backends import BACKENDS
from ..inference.devices import Precision
from ..inference.weights import Weights
from ..ranges import Range

NODE_NAME = 'dr_stereo_node'
IMAGE_TRANSPORTS = ('raw', 'compressed')
#: Values of the ``weights`` parameter: the shipped weights' names, lower case.
WEIGHTS_CHOICES = tuple(name.lower() for name in Weights.__members__)
#: Parameters ROS itself adds or reads (ignored by :func:`settings_from_parameters`).
ROS_PARAMETER_PREFIXES = ('qos_overrides.', 'use_sim_time', 'start_type_description_service')


@dataclass(frozen=True)
class ParameterSpec:
    """
    One parameter: ``default`` (bool, int, float or str; fixes its type), range, description.

    :ivar read_only: a change needs a restart (the node refuses it).
    :ivar minimum: inclusive bound or None (``maximum`` too; ``limits`` sets both).
    :ivar choices: allowed strings, or empty for any.
    """

    name: str
    default: Union[bool, int, float, str]
    description: str
    read_only: bool = False
    minimum: Optional[float] = None
    maximum: Optional[float] = None
    choices: Tuple[str, ...] = ()
    limits: Optional[Range] = None

    def __post_init__(self) -> None:
        """Take the bounds from ``limits``."""
        if self.limits is not None:
            object.__setattr__(self, 'minimum', self.limits.minimum)
            object.__setattr__(self, 'maximum', self.limits.maximum)

    def validate(self, value: Any) -> Union[bool, int, float, str]:
        """Return ``value`` as this parameter's type; raise ValueError for a bad type or range."""
        kind = type(self.default)
        if kind is float and isinstance(value, int) and not isinstance(value, bool):
            value = float(value)
        if type(value) is not kind:
            msg = (f'parameter {self.name!r} must be {kind.__name__}, got '
                   f'{type(value).__name__} {value!r}')
            raise ValueError(msg)
        if kind in (int, float):
            if not math.isfinite(value) or (
                    self.minimum is not None and value < self.minimum) or (
                    self.maximum is not None and value > self.maximum):
                msg = (f'parameter {self.name!r} = {value!r} is outside '
                       f'[{self.minimum}, {self.maximum}]')
                raise ValueError(msg)
        if self.choices and value not in self.choices:
            msg = f'parameter {self.name!r} = {value!r} is not one of {self.choices}'
            raise ValueError(msg)
        return value


PARAMETERS: Tuple[ParameterSpec, ...] = (
    ParameterSpec('checkpoint', '', 'DR-Stereo checkpoint file; empty = the shipped '
                  '`weights` (random, with a warning, if not installed)', read_only=True),
    ParameterSpec('weights', 'default', "shipped network for an empty checkpoint: 'default' "
                  "or 'fast' (docs/fast.md)", read_only=True, choices=WEIGHTS_CHOICES),
    ParameterSpec('device', 'auto', "torch device: 'auto' (CUDA if available), 'cpu', "
                  "'cuda' or 'cuda:N'", read_only=True),
    ParameterSpec('precision', 'auto', "'auto' (bf16 on CPUs with AMX/AVX512-BF16, else "
                  "fp32; bf16/fp16 on CUDA), 'fp32', 'bf16', 'fp16' (CUDA only) or 'int8' "
                  '(backend openvino only)', read_only=True,
                  choices=tuple(p.value for p in Precision)),
    ParameterSpec('backend', 'torch', "'torch', or 'onnxruntime' / 'openvino' (fp32 CPU "
                  'runtimes of an ONNX export of the network, exported on first use at '
                  'each padded image size and cached)', read_only=True, choices=BACKENDS),
    ParameterSpec('image_transport', 'raw', "'raw' subscribes to .../image_rect "
                  "(sensor_msgs/Image), 'compressed' to .../image_rect/compressed "
                  '(sensor_msgs/CompressedImage, jpeg or png)', read_only=True,
                  choices=IMAGE_TRANSPORTS),
    ParameterSpec('iterations', 0, 'GRU refinement updates per pair (fewer = faster, '
                  "coarser); 0 = the network's default", limits=ranges.ITERATIONS),
    ParameterSpec('downscale', 1.0, 'run the network on images resized by this factor; '
                  'outputs stay at input resolution', limits=ranges.DOWNSCALE),
    ParameterSpec('max_memory_mb', 0, 'MiB one inference may use (a larger pair runs at '
                  'a lower internal resolution); 0 = 1/4 of the available, at most 3072',
                  limits=ranges.MAX_MEMORY_MB),
    ParameterSpec('max_disparity', 0.0, 'disparities x_l - x_r (input pixels) above this '
                  "are invalid; 0 = the network's range, max_disp / the downscale it ran at",
                  limits=ranges.MAX_DISPARITY),
    ParameterSpec('gate_mode', GateMode.ERROR_RATE.value, 'how depth_filtered (and '
                  "points2) keep pixels: 'error_rate' keeps, per frame, the most certain "
                  'pixels whose mean error probability is at most max_error_rate; '
                  "'threshold' keeps those whose uncertainty is at most "
                  'uncertainty_threshold', choices=tuple(m.value for m in GateMode)),
    ParameterSpec('max_error_rate', 0.03, "gate_mode 'error_rate': the expected fraction "
                  'of kept pixels off by more than 2 px (0 keeps only certain ones, 1 '
                  'keeps all)', limits=ranges.MAX_ERROR_RATE),
    ParameterSpec('uncertainty_threshold', 0.5, "gate_mode 'threshold': depth_filtered "
                  '(and points2) keep pixels whose uncertainty is at most this; 1 keeps '
                  'all', limits=ranges.UNCERTAINTY_THRESHOLD),
    ParameterSpec('min_depth', 0.0, 'metres; closer depths are published as -Inf '
                  '(REP 117); 0 = no limit', limits=ranges.MIN_DEPTH),
    ParameterSpec('max_depth', 0.0, 'metres; farther depths are published as +Inf '
                  '(REP 117); 0 = no limit', limits=ranges.MAX_DEPTH),
    ParameterSpec('publish_points', False, 'also publish points2, an organised xyz+rgb '
                  'PointCloud2 of depth_filtered'),
    ParameterSpec('approximate_sync', False, 'pair the nearest left/right stamps (at most '
                  'approximate_sync_tolerance_seconds apart when that is non-zero) instead '
                  'of equal stamps'),
    ParameterSpec('approximate_sync_tolerance_seconds', 0.0, 'largest stamp difference '
                  'that pairs in approximate sync (keep below half the frame period); '
                  '0.0 = no bound, the nearest stamps pair', limits=ranges.SYNC_TOLERANCE),
    ParameterSpec('queue_size', 5, 'messages kept per input while waiting for partners',
                  limits=ranges.QUEUE_SIZE),
)

SPECS: Dict[str, ParameterSpec] = {spec.name: spec for spec in PARAMETERS}


def defaults() -> Dict[str, Any]:
    """Return every parameter's default value."""
    return {spec.name: spec.default for spec in PARAMETERS}


@dataclass(frozen=True)
class StereoConfig:
    """All settings from parameters: ``model``, ``processing``, ``sync``, ``image_transport``."""

    model: ModelSettings = field(default_factory=ModelSettings)
    processing: ProcessingSettings = field(default_factory=ProcessingSettings)
    sync: SyncSettings = field(default_factory=SyncSettings)
    image_transport: str = 'raw'


def settings_from_parameters(values: Mapping[str, Any]) -> StereoConfig:
    """Build the settings from parameter values (defaults for missing); raise ValueError if bad."""
    unknown = sorted(name for name in values if name not in SPECS
                     and not name.startswith(ROS_PARAMETER_PREFIXES))
    if unknown:
        msg = f'unknown parameters {unknown}; known: {sorted(SPECS)}'
        raise ValueError(msg)
    v = defaults()
    v.update({name: SPECS[name].validate(value) for name, value in values.items()
              if name in SPECS})
    return StereoConfig(
        model=ModelSettings(checkpoint=v['checkpoint'], weights=v['weights'],
                            device=v['device'],
                            precision=v['precision'], backend=v['backend']),
        processing=ProcessingSettings(
            iterations=v['iterations'], downscale=v['downscale'],
            max_disparity=v['max_disparity'], gate_mode=GateMode(v['gate_mode']),
            max_error_rate=v['max_error_rate'],
            uncertainty_threshold=v['uncertainty_threshold'], min_depth=v['min_depth'],
            max_depth=v['max_depth'], publish_points=v['publish_points'],
            max_memory_mb=v['max_memory_mb']),
        sync=SyncSettings(approximate=v['approximate_sync'],
                          tolerance_seconds=v['approximate_sync_tolerance_seconds'],
                          queue_size=v['queue_size']),
        image_transport=v['image_transport'])


def load_parameters_file(path: Union[str, Path], node_name: str = NODE_NAME) -> Dict[str, Any]:
    """
    Return this node's parameters from a ``--params-file`` YAML.

    ``/**`` entries apply first, then ``node_name``'s; nested keys are joined with dots.

    :raises ValueError: when the file is not a ROS 2 parameter file.
    """
    with open(path, encoding='utf-8') as stream:
        data = yaml.safe_load(stream) or {}
    if not isinstance(data, dict):
        msg = f'{path}: expected a mapping of node names to ros__parameters'
        raise ValueError(msg)
    params: Dict[str, Any] = {}
    matched = False
    for key in sorted(data, key=lambda k: k != '/**'):
        name = str(key).rsplit('/', 1)[-1]
        if key == '/**' or name == node_name:
            section = data[key]
            if not isinstance(section, dict) or 'ros__parameters' not in section:
                msg = f'{path}: {key!r} has no ros__parameters mapping'
                raise ValueError(msg)
            params.update(_flatten(section['ros__parameters'] or {}))
            matched = True
    if not matched:
        msg = f'{path}: no section for node {node_name!r} (or /**)'
        raise ValueError(msg)
    return params


def _flatten(mapping: Mapping[str, Any], prefix: str = '') -> Dict[str, Any]:
    flat: Dict[str, Any] = {}
    for key, value in mapping.items():
        name = f'{prefix}{key}'
        if isinstance(value, dict):
            flat.update(_flatten(value, name + '.'))
        else:
            flat[name] = value
    return flat
