"""Tests of the parameter table, the params file and settings built from them."""

from pathlib import Path

from dr_stereo_ros.inference import StereoEstimator, Weights
from dr_stereo_ros.processing.parameters import (defaults, load_parameters_file, PARAMETERS,
                                                 settings_from_parameters, SPECS)
from dr_stereo_ros.processing.processor import ProcessingSettings, StereoProcessor
from dr_stereo_ros.processing.sync import SyncSettings
import pytest

CONFIG = Path(__file__).resolve().parents[2] / 'config' / 'dr_stereo.yaml'


def test_config_file_holds_exactly_the_defaults():
    """config/dr_stereo.yaml lists every parameter with its default value and type."""
    values = load_parameters_file(CONFIG)
    assert values == defaults()
    assert all(type(values[name]) is type(spec.default) for name, spec in SPECS.items())
    config = settings_from_parameters(values)
    assert config.processing == ProcessingSettings()
    assert config.sync == SyncSettings()
    assert config.image_transport == 'raw'
    assert config.model.backend == 'torch'


def test_read_only_parameters_are_the_reload_ones():
    """Exactly the parameters that need a reload are read-only."""
    read_only = {spec.name for spec in PARAMETERS if spec.read_only}
    assert read_only == {'checkpoint', 'weights', 'device', 'precision', 'backend',
                         'image_transport'}
    assert all(spec.description for spec in PARAMETERS)


def test_params_file_sections(tmp_path):
    """/** applies first, the node's own section wins; nested keys get dotted."""
    path = tmp_path / 'p.yaml'
    path.write_text('/**:\n  ros__parameters:\n    queue_size: 9\n    downscale: 0.5\n'
                    '/robot/dr_stereo_node:\n  ros__parameters:\n    downscale: 0.25\n'
                    '    max_depth: 20\n    qos_overrides:\n      /x:\n        depth: 3\n')
    values = load_parameters_file(path)
    assert values['queue_size'] == 9 and values['downscale'] == 0.25
    assert values['qos_overrides./x.depth'] == 3
    config = settings_from_parameters(values)
    assert config.processing.max_depth == 20.0 and config.sync.queue_size == 9
    other = tmp_path / 'other.yaml'
    other.write_text('some_other_node:\n  ros__parameters:\n    queue_size: 1\n')
    with pytest.raises(ValueError, match='no section'):
        load_parameters_file(other)


@pytest.mark.parametrize('values', [
    {'no_such_parameter': 1},
    {'downscale': 0.0},
    {'downscale': 'half'},
    {'iterations': 1.5},
    {'uncertainty_threshold': 1.5},
    {'gate_mode': 'risk'},
    {'max_error_rate': -0.1},
    {'precision': 'fp8'},
    {'backend': 'tensorrt'},
    {'image_transport': 'theora'},
    {'min_depth': 5.0, 'max_depth': 2.0},
])
def test_invalid_values_are_refused(values):
    """Unknown names, wrong types and out-of-range values raise ValueError."""
    with pytest.raises(ValueError):
        settings_from_parameters(values)


def test_ros_parameters_are_ignored():
    """use_sim_time and qos_overrides.* are ROS's, not errors."""
    config = settings_from_parameters({'use_sim_time': True, 'qos_overrides./a.depth': 1})
    assert config.processing == ProcessingSettings()


def test_fast_params_file_picks_the_fast_weights_with_a_gate_that_keeps_pixels():
    """config/dr_stereo_fast.yaml: the default 3 % gate keeps nothing with these weights."""
    values = load_parameters_file(CONFIG.with_name('dr_stereo_fast.yaml'))
    assert values == {'weights': 'fast', 'max_error_rate': 0.10}
    config = settings_from_parameters(values)
    assert config.processing == ProcessingSettings(max_error_rate=0.10)
    assert config.model.weights is Weights.FAST
    estimator = StereoEstimator.from_pretrained(Weights.FAST, device='cpu', precision='fp32')
    assert StereoProcessor(estimator, config.processing).gate_warning() is None
    assert 'keep no pixel' in StereoProcessor(estimator, ProcessingSettings()).gate_warning()
