"""Tests of the stereo pair and calibration types."""

from dr_stereo_ros.evaluation.pairs import StereoCalibration, StereoPairWithGT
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


def test_pair_rejects_mismatched_arrays():
    image = np.zeros((4, 5, 3), np.uint8)
    disp = np.ones((4, 5), np.float32)
    pair = StereoPairWithGT('ok', image, image, disp, np.ones((4, 5), bool))
    assert pair.size == (4, 5)
    with pytest.raises(ValueError, match='do not match'):
        StereoPairWithGT('bad', image, image[:, :4], disp, np.ones((4, 5), bool))
    with pytest.raises(ValueError, match='bool'):
        StereoPairWithGT('bad', image, image, disp, np.ones((4, 5)))
    with pytest.raises(ValueError, match='uint8'):
        StereoPairWithGT('bad', image.astype(float), image.astype(float), disp,
                         np.ones((4, 5), bool))
