"""Tests of the held-out Motorcycle pair loader (evaluation only)."""

from dr_stereo_ros.data.motorcycle import load_motorcycle, MOTORCYCLE_CALIBRATION
import numpy as np
import pytest


def test_motorcycle_pair_size_validity_and_calibration():
    pair = load_motorcycle()
    assert pair.size == (500, 741) and pair.left.shape == (500, 741, 3)
    assert pair.valid.mean() == pytest.approx(0.926, abs=0.001)
    assert np.all(np.isnan(pair.disparity[~pair.valid]))
    assert 7.0 < np.nanmin(pair.disparity) and np.nanmax(pair.disparity) < 61.0
    cal = pair.calibration
    assert cal is MOTORCYCLE_CALIBRATION
    assert cal.doffs == pytest.approx(31.086)
    assert cal.projection('right')[0, 3] == pytest.approx(-994.978 * 0.193001)
    # Z = f * B / (d + doffs): 50 px -> 994.978 * 0.193001 / 81.086 m.
    depth = cal.depth_from_disparity(np.array([[50.0, np.nan, -40.0]]))
    assert depth[0, 0] == pytest.approx(994.978 * 0.193001 / 81.086, rel=1e-5)
    assert np.isnan(depth[0, 1]) and np.isnan(depth[0, 2])
