"""Which network to load (:class:`ModelSettings`) and the :class:`StereoEstimator` of it."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Callable, Optional

from .processor import ProcessingSettings
from ..inference import StereoEstimator, Weights
from ..inference.backends import BACKENDS
from ..inference.devices import DeviceChoice, Precision
from ..model import DRStereoConfig

RANDOM_WEIGHTS_WARNING = (
    'NO TRAINED WEIGHTS: checkpoint is empty and the bundled weights {path} are not '
    'installed, so a RANDOMLY INITIALISED lite network is running. Its disparity, '
    'uncertainty and depth are meaningless; this only exercises the plumbing. Set the '
    'checkpoint parameter to a trained dr_stereo_ros checkpoint.')


@dataclass(frozen=True)
class ModelSettings:
    """
    Which network to load and where; a change needs a reload.

    :ivar checkpoint: a checkpoint file; empty: the shipped ``weights``.
    :ivar weights: a :class:`~dr_stereo_ros.inference.weights.Weights` member or its name.
    :ivar device: 'auto', 'cpu', 'cuda' or 'cuda:N'; ``backend``: torch, onnxruntime, openvino.
    :ivar precision: a :class:`~dr_stereo_ros.inference.devices.Precision` or its name.
    :raises ValueError: for an unknown precision, device or backend name.
    """

    checkpoint: str = ''
    weights: Weights = Weights.DEFAULT
    device: str = 'auto'
    precision: Precision = Precision.AUTO
    backend: str = 'torch'

    def __post_init__(self) -> None:
        """Parse the precision and weights; check the device and backend names."""
        object.__setattr__(self, 'precision', Precision.parse(self.precision))
        if not isinstance(self.weights, Weights):
            object.__setattr__(self, 'weights', Weights.parse(str(self.weights)))
        object.__setattr__(self, 'device', str(DeviceChoice.parse(self.device)))
        if self.backend not in BACKENDS:
            msg = f'backend must be one of {BACKENDS}, got {self.backend!r}'
            raise ValueError(msg)


def create_estimator(model: ModelSettings, processing: Optional[ProcessingSettings] = None,
                     *, warn: Callable[[str], None] = print) -> StereoEstimator:
    """
    Load ``model``'s network; an empty checkpoint: its shipped weights (else random + ``warn``).

    :raises FileNotFoundError: when a non-empty checkpoint does not exist.
    :raises ValueError: for an unusable device, precision or checkpoint.
    """
    processing = processing or ProcessingSettings()
    kwargs = {'device': model.device, 'precision': model.precision,
              'backend': model.backend,
              'iterations': processing.iterations or None,
              'downscale': processing.downscale,
              'max_memory_mb': processing.max_memory_mb}
    if model.checkpoint:
        if not Path(model.checkpoint).is_file():
            msg = (f'checkpoint {model.checkpoint!r} does not exist; give a dr_stereo_ros '
                   'checkpoint file or leave it empty for the bundled weights')
            raise FileNotFoundError(msg)
        return StereoEstimator(model.checkpoint, **kwargs)
    try:
        return StereoEstimator.from_pretrained(model.weights, **kwargs)
    except FileNotFoundError:
        warn(RANDOM_WEIGHTS_WARNING.format(path=model.weights.info.path))
        return StereoEstimator(None, DRStereoConfig.preset(model.weights.info.preset),
                               **kwargs)
