"""The uncertainty map (UncertaintyCalibration) and the error-rate gate on it."""

import math

from dr_stereo_ros.inference import (CalibrationError, error_rate_gate, error_rate_threshold,
                                     StereoEstimator, StereoResult, UncertaintyCalibration)
from dr_stereo_ros.inference.uncertainty_map import knots_from_points, METADATA_KEY
from dr_stereo_ros.model import DRStereo, DRStereoConfig
from dr_stereo_ros.model.checkpoint import (CheckpointError, read_checkpoint, save_checkpoint,
                                            update_metadata)
from dr_stereo_ros.processing import GateMode, MessageClasses, ProcessingSettings, StereoProcessor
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


def test_keeps_the_largest_most_certain_prefix_within_the_rate():
    u = np.array([[0.5, 0.0, 0.1], [0.2, 0.04, 0.9]], np.float32)
    # Sorted: 0, .04, .1, .2, .5, .9 -> running means 0, .02, .047, .085, .168, ...
    np.testing.assert_array_equal(error_rate_gate(u, 0.09),
                                  [[False, True, True], [True, True, False]])
    assert error_rate_threshold(u, 0.09) == pytest.approx(0.2)
    np.testing.assert_array_equal(error_rate_gate(u, 0.02), u <= 0.04)  # mean exactly .02
    assert error_rate_gate(u, 0.019).sum() == 1


def test_ties_are_kept_or_dropped_together():
    u = np.array([0.0, 0.1, 0.1, 0.1, 0.3])
    # Keeping one 0.1 gives mean .05, all three .075: cut only between runs.
    np.testing.assert_array_equal(error_rate_gate(u, 0.06), [True, False, False, False, False])
    np.testing.assert_array_equal(error_rate_gate(u, 0.075), [True, True, True, True, False])


def test_nan_is_never_kept_and_does_not_count():
    u = np.array([np.nan, 0.02, 0.04, np.nan])
    np.testing.assert_array_equal(error_rate_gate(u, 0.03), [False, True, True, False])
    assert error_rate_threshold(np.full(3, np.nan), 0.5) == -math.inf
    assert not error_rate_gate(np.full((2, 2), np.nan), 1.0).any()
    assert not error_rate_gate(np.zeros((0, 4)), 0.5).any()


def test_all_certain_all_uncertain_and_the_extreme_targets():
    certain = np.zeros((3, 4), np.float32)
    assert error_rate_gate(certain, 0.0).all()
    doubtful = np.full((3, 4), 0.8, np.float32)
    assert not error_rate_gate(doubtful, 0.05).any()
    assert error_rate_gate(doubtful, 0.8).all()
    mixed = np.array([0.0, 0.0, 1e-3, 0.7, 1.0])
    np.testing.assert_array_equal(error_rate_gate(mixed, 0.0), [True, True, False, False, False])
    assert error_rate_gate(mixed, 1.0).all()
    for bad in (-0.01, 1.01, math.nan):
        with pytest.raises(ValueError, match='max_error_rate'):
            error_rate_gate(mixed, bad)


def test_matches_a_brute_force_search_on_random_frames():
    rng = np.random.default_rng(3)
    for trial in range(20):
        u = np.round(rng.beta(0.5, 3.0, size=200), 2)  # rounding makes ties
        target = float(rng.uniform(0.0, 0.3))
        kept = error_rate_gate(u, target)
        order = np.sort(u)
        best = max((k for k in range(u.size + 1)
                    if (k == 0 or order[:k].mean() <= target + 1e-12)
                    and (k == u.size or k == 0 or order[k] != order[k - 1])), default=0)
        assert kept.sum() == best, trial
