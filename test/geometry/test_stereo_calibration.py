"""Tests of the one stereo calibration type: matrices, depth with doffs, scaling, from P."""

from dr_stereo_ros import geometry
from dr_stereo_ros.geometry import StereoCalibration
import numpy as np
import pytest

CAL = StereoCalibration(fx=400.0, fy=410.0, cx_left=99.5, cx_right=109.5, cy=59.5,
                        baseline=0.1, width=200, height=120)


def test_calibration_matrices_and_depth():
    k = CAL.intrinsics('right')
    np.testing.assert_allclose(k, [[400, 0, 109.5], [0, 410, 59.5], [0, 0, 1]])
    assert CAL.projection('left')[0, 3] == 0.0
    assert CAL.projection('right')[0, 3] == pytest.approx(-40.0)
    assert CAL.doffs == pytest.approx(10.0)
    # Z = 400 * 0.1 / (30 + 10) = 1 m; d + doffs <= 0 is undefined.
    np.testing.assert_allclose(CAL.depth_from_disparity(np.array([30.0, -10.0, np.inf])),
                               [1.0, np.nan, np.nan])
    with pytest.raises(ValueError):
        CAL.intrinsics('centre')
    with pytest.raises(ValueError):
        StereoCalibration(400.0, 400.0, 0.0, 0.0, 0.0, 0.0, 10, 10)


def test_scaled_calibration_keeps_pixel_centres():
    half = CAL.scaled(0.5)
    assert (half.width, half.height) == (100, 60)
    assert half.fx == pytest.approx(200.0) and half.cx_left == pytest.approx(49.5)
    assert half.doffs == pytest.approx(5.0)  # disparities halve with the image


def test_calibration_values_matrices_and_scaling():
    """K, P, f*B, the offsets, depth and a resize of a hand-made calibration."""
    calib = StereoCalibration(fx=500.0, fy=520.0, cx_left=319.5, cx_right=339.5, cy=239.5,
                              baseline=0.12, width=640, height=480)
    assert calib.focal_baseline == pytest.approx(60.0)
    assert calib.principal_offset == pytest.approx(-20.0)
    assert calib.doffs == pytest.approx(20.0)
    np.testing.assert_allclose(calib.intrinsics('left'),
                               [[500, 0, 319.5], [0, 520, 239.5], [0, 0, 1]])
    np.testing.assert_allclose(calib.projection('right'),
                               [[500, 0, 339.5, -60.0], [0, 520, 239.5, 0], [0, 0, 1, 0]])
    # 60 / (40 + 20) = 1 m, 60 / (10 + 20) = 2 m; d + doffs <= 0 and NaN are undefined.
    np.testing.assert_allclose(
        calib.depth_from_disparity(np.array([40.0, 10.0, -20.0, -30.0, np.nan])),
        [1.0, 2.0, np.nan, np.nan, np.nan])
    half = calib.scaled(0.5)
    assert (half.fx, half.fy, half.baseline) == (250.0, 260.0, 0.12)
    assert (half.cx_left, half.cx_right, half.cy) == (159.5, 169.5, 119.5)
    assert (half.width, half.height) == (320, 240)
    assert calib.scaled(1e-4).width == 1  # never an empty image
    with pytest.raises(ValueError, match='factor'):
        calib.scaled(0.0)
    with pytest.raises(ValueError, match='side'):
        calib.projection('middle')


@pytest.mark.parametrize('field, value', [
    ('fx', 0.0), ('fx', -500.0), ('fy', -520.0), ('baseline', 0.0), ('baseline', -0.1),
    ('width', 0), ('height', 0)])
def test_calibration_rejects_impossible_values(field, value):
    """Construction refuses fx, fy, baseline <= 0 and an empty size with a plain ValueError."""
    values = {'fx': 500.0, 'fy': 500.0, 'cx_left': 10.0, 'cx_right': 10.0, 'cy': 10.0,
              'baseline': 0.1, 'width': 20, 'height': 20}
    values[field] = value
    with pytest.raises(ValueError) as info:
        StereoCalibration(**values)
    assert type(info.value) is ValueError


def test_from_projections_round_trips_and_keeps_doffs():
    """P_l and P_r give fx, fy, both cx, cy and B = -P_r[3] / P_r[0]; the Ps come back."""
    calib = StereoCalibration.from_projections(CAL.projection('left'),
                                               CAL.projection('right').reshape(-1), 200, 120)
    assert calib == CAL
    assert calib.doffs == pytest.approx(10.0) and calib.baseline == pytest.approx(0.1)
    with pytest.raises(ValueError, match='12 values'):
        StereoCalibration.from_projections(np.zeros(9), CAL.projection('right'), 200, 120)
    with pytest.raises(ValueError, match='baseline'):
        StereoCalibration.from_projections(CAL.projection('left'), CAL.projection('left'),
                                           200, 120)


def test_depth_and_points_functions():
    """The module-level functions the calibration and the node's processing use."""
    depth = geometry.depth_from_disparity(np.array([[30.0, 0.0, -15.0]]), 400.0, 0.1,
                                          principal_offset=-10.0, max_depth=1.5)
    # d + doffs = 40 px: 1 m; 10 px: 4 m, beyond max_depth so +Inf; -5 px: a failed match.
    np.testing.assert_allclose(depth, [[1.0, np.inf, np.nan]])
    points = geometry.points_from_depth(np.array([[2.0, np.inf]], np.float32),
                                        fx=400.0, fy=410.0, cx=0.0, cy=0.0)
    np.testing.assert_allclose(points[0, 0], [0.0, 0.0, 2.0])
    assert np.isnan(points[0, 1]).all()
