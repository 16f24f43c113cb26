"""Loading the estimator a ModelSettings names (processing.loading)."""

from pathlib import Path

from dr_stereo_ros.inference import BUNDLED_WEIGHTS, StereoEstimator
from dr_stereo_ros.inference import weights as weights_module
from dr_stereo_ros.processing import loading
from dr_stereo_ros.processing.loading import ModelSettings
from dr_stereo_ros.processing.processor import ProcessingSettings
import pytest


def test_empty_checkpoint_loads_the_bundled_weights_with_the_settings():
    warnings = []
    estimator = loading.create_estimator(
        ModelSettings(device='cpu', precision='fp32'),
        ProcessingSettings(iterations=2, downscale=0.5), warn=warnings.append)
    assert estimator.checkpoint == BUNDLED_WEIGHTS
    assert (estimator.iterations, estimator.downscale, estimator.precision) == (2, 0.5, 'fp32')
    assert warnings == []


def test_missing_bundled_weights_fall_back_to_a_random_lite_network_loudly(monkeypatch,
                                                                           tmp_path):
    missing = tmp_path / 'dr_stereo_lite.pt'
    monkeypatch.setattr(weights_module, 'WEIGHTS_DIR', tmp_path)
    warnings = []
    estimator = loading.create_estimator(ModelSettings(device='cpu', precision='fp32'),
                                         warn=warnings.append)
    assert estimator.checkpoint is None
    assert estimator.config.hidden_dims == (64, 64, 64)  # the lite architecture
    assert len(warnings) == 1
    assert 'RANDOMLY INITIALISED' in warnings[0] and str(missing) in warnings[0]
    with pytest.raises(FileNotFoundError, match='shipped weights .* are missing'):
        StereoEstimator.from_pretrained()


def test_a_named_checkpoint_must_exist(tmp_path):
    path = Path(tmp_path / 'nope.pt')
    with pytest.raises(FileNotFoundError, match="checkpoint '.*nope.pt' does not exist"):
        loading.create_estimator(ModelSettings(checkpoint=str(path), device='cpu'))


def test_the_backend_setting_reaches_the_estimator():
    """The backend and int8 come through; nothing is exported before the first estimate."""
    estimator = loading.create_estimator(ModelSettings(backend='openvino', precision='int8'))
    assert estimator.backend.value == 'openvino' and estimator.precision == 'int8'
    assert estimator.exported_path is None and not estimator.channels_last
    with pytest.raises(ValueError, match='backend must be one of'):
        ModelSettings(backend='tensorrt')


def test_the_weights_setting_picks_a_shipped_network_and_names_the_choices():
    from dr_stereo_ros.inference import Weights
    from dr_stereo_ros.model import Architecture
    estimator = loading.create_estimator(ModelSettings(weights='fast', device='cpu',
                                                       precision='fp32'))
    assert estimator.checkpoint == Weights.FAST.info.path
    assert estimator.config.architecture is Architecture.FAST
    assert ModelSettings(weights='default').weights is Weights.DEFAULT
    with pytest.raises(ValueError, match='choose one of: lite_imagenet, fast, default'):
        ModelSettings(weights='tiny')
