"""UncertaintyCalibration: validation, storage in checkpoints, one map everywhere."""

from dr_stereo_ros.inference import (CalibrationError, StereoEstimator, StereoResult,
                                     UncertaintyCalibration)
from dr_stereo_ros.inference.calibration import knots_from_points, METADATA_KEY
from dr_stereo_ros.model import DRStereo, DRStereoConfig
from dr_stereo_ros.model.checkpoint import (CheckpointError, read_checkpoint, save_checkpoint,
                                            update_metadata)
from dr_stereo_ros.processing import (GateMode, MessageClasses, ProcessingSettings,
                                      StereoProcessor)
import numpy as np
import pytest
from rosbags.typesys import get_typestore, Stores
from stereo_messages import image_msg, motorcycle_infos
import torch

CLASSES = MessageClasses.from_typestore(get_typestore(Stores.ROS2_JAZZY))
MAP = UncertaintyCalibration((0.0, 0.2, 1.0), (0.01, 0.3, 0.9),
                             fitted_on={'method': 'hand-made'})


def test_map_interpolates_monotonically_and_keeps_nan():
    u = np.array([[0.0, 0.1, 0.2], [0.6, 1.0, np.nan]], np.float32)
    p = MAP(u)
    assert p.dtype == np.float32 and p.shape == u.shape
    np.testing.assert_allclose(p[0], [0.01, 0.155, 0.3], rtol=1e-6)
    np.testing.assert_allclose(p[1, :2], [0.6, 0.9], rtol=1e-6)
    assert np.isnan(p[1, 2])
    grid = np.linspace(0, 1, 1001, dtype=np.float32)
    assert np.all(np.diff(MAP(grid)) >= 0)
    np.testing.assert_allclose(MAP(np.array([-1.0, 2.0])), [0.01, 0.9])


@pytest.mark.parametrize('u, p, match', [
    ((0.0, 0.5), (0.1, 0.2, 0.3), 'knots'),
    ((0.1, 1.0), (0.1, 0.2), 'rise strictly from 0 to 1'),
    ((0.0, 0.5, 0.5, 1.0), (0, 0, 0, 1), 'rise strictly'),
    ((0.0, 0.5, 1.0), (0.3, 0.2, 0.4), 'non-decreasing'),
    ((0.0, 1.0), (0.0, 1.2), 'within'),
    ((0.0, 1.0), (0.0, float('nan')), 'finite'),
])
def test_malformed_knots_are_refused(u, p, match):
    with pytest.raises(CalibrationError, match=match):
        UncertaintyCalibration(u, p)


def test_dict_round_trip_and_version_check():
    data = MAP.to_dict()
    assert data['format'] == 'dr_stereo_ros/uncertainty_calibration' and data['version'] == 1
    assert UncertaintyCalibration.from_dict(data) == MAP
    with pytest.raises(CalibrationError, match='version'):
        UncertaintyCalibration.from_dict({**data, 'version': 99})
    with pytest.raises(CalibrationError, match='not a'):
        UncertaintyCalibration.from_dict({'u': [0, 1]})
    with pytest.raises(CalibrationError, match='incomplete'):
        UncertaintyCalibration.from_dict({k: v for k, v in data.items() if k != 'p'})
    assert UncertaintyCalibration.from_metadata({}) is None


def test_knots_are_thinned_to_the_limit_and_span_zero_to_one():
    u = np.linspace(0.01, 0.99, 500)
    u_k, p_k = knots_from_points(u, np.sqrt(u), max_knots=20)
    assert len(u_k) <= 20 and u_k[0] == 0.0 and u_k[-1] == 1.0
    UncertaintyCalibration(u_k, p_k)  # valid
    assert np.max(np.abs(np.interp(u, u_k, p_k) - np.sqrt(u))) < 0.03


@pytest.fixture(scope='module')
def checkpoints(tmp_path_factory):
    """Return a random-init lite checkpoint without a map, and the same one with MAP."""
    torch.manual_seed(0)
    folder = tmp_path_factory.mktemp('calibration')
    plain = save_checkpoint(folder / 'plain.pt', DRStereo(DRStereoConfig.lite()),
                            metadata={'steps': 3})
    calibrated = update_metadata(plain, {METADATA_KEY: MAP.to_dict()},
                                 output=folder / 'calibrated.pt')
    return plain, calibrated


def test_the_map_is_stored_loaded_and_applied_by_the_estimator(checkpoints):
    plain, calibrated = checkpoints
    assert read_checkpoint(calibrated)['metadata']['steps'] == 3  # the rest is kept
    raw = StereoEstimator(plain, device='cpu', precision='fp32', iterations=1)
    est = StereoEstimator(calibrated, device='cpu', precision='fp32', iterations=1)
    off = StereoEstimator(calibrated, device='cpu', precision='fp32', iterations=1,
                          calibrate=False)
    assert raw.calibration is None and off.calibration is None and est.calibration == MAP
    assert 'raw (uncalibrated)' in raw.describe() and 'raw (uncalibrated)' in off.describe()
    assert 'calibrated to P(|e| > 2 px)' in est.describe()
    rng = np.random.default_rng(0)
    left = rng.integers(0, 256, (32, 64, 3), dtype=np.uint8)
    right = np.roll(left, -3, axis=1)
    u_raw = raw.estimate(left, right).uncertainty
    np.testing.assert_array_equal(off.estimate(left, right).uncertainty, u_raw)
    np.testing.assert_allclose(est.estimate(left, right).uncertainty, MAP(u_raw), atol=1e-6)

    # The processing core (node, replay) publishes the estimator's values. (A random
    # network's disparity may be invalid anywhere: pin it, keep its uncertainty.)
    est_estimate = est.estimate
    est.estimate = lambda a, b: StereoResult(np.full((32, 64), 5.0, np.float32),
                                             est_estimate(a, b).uncertainty)
    stamp = 5_000_000_000
    infos = motorcycle_infos(CLASSES, 32, 64, stamp)
    msgs = [image_msg(CLASSES, img, 'rgb8', stamp) for img in (left, right)]
    processor = StereoProcessor(est, ProcessingSettings(gate_mode=GateMode.ERROR_RATE,
                                                        iterations=1))
    result = processor.process(*msgs, *infos)
    measured = np.zeros((32, 64), bool)
    measured[:, 5:] = True  # columns 0-4 match left of the right view: U = 1
    np.testing.assert_array_equal(result.uncertainty[~measured], 1.0)
    np.testing.assert_allclose(result.uncertainty[measured], MAP(u_raw)[measured], atol=1e-6)


def test_a_malformed_stored_map_names_the_file(checkpoints, tmp_path):
    plain, _ = checkpoints
    bad = update_metadata(plain, {METADATA_KEY: {**MAP.to_dict(), 'p': [0.5, 0.4, 0.3]}},
                          output=tmp_path / 'bad.pt')
    with pytest.raises(CheckpointError, match='bad.pt.*non-decreasing'):
        StereoEstimator(bad, device='cpu')
