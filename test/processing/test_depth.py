"""Tests of disparity to depth (REP 117/118) and point cloud geometry."""

import math

from dr_stereo_ros.geometry import depth_from_disparity, points_from_depth
from dr_stereo_ros.processing.depth import gate_by_uncertainty, pack_rgb
import numpy as np
import pytest
from stereo_messages import MOTORCYCLE_B, MOTORCYCLE_DOFFS, MOTORCYCLE_F


def test_motorcycle_depth_uses_principal_offset():
    """Z = f*B/(d - (cx_l - cx_r)) = f*B/(d + doffs), not f*B/d."""
    d = np.array([[0.0, 10.0, 50.5, 120.0]], np.float32)
    depth = depth_from_disparity(d, MOTORCYCLE_F, MOTORCYCLE_B,
                                 principal_offset=-MOTORCYCLE_DOFFS)
    expected = MOTORCYCLE_F * MOTORCYCLE_B / (d.astype(np.float64) + MOTORCYCLE_DOFFS)
    np.testing.assert_allclose(depth, expected, rtol=1e-6)
    assert depth.dtype == np.float32
    assert depth[0, 0] == pytest.approx(6.1773, abs=1e-3)


def test_rep117_special_values():
    """Give NaN for invalid or beyond infinity, +Inf at infinity or too far, -Inf too close."""
    d = np.array([np.nan, np.inf, -1.0, 0.0, 2.0, 20.0, 200.0], np.float32)
    depth = depth_from_disparity(d, 100.0, 0.1, min_depth=0.1, max_depth=4.0)
    # f*B = 10: d=2 -> 5 m (> max), d=20 -> 0.5 m, d=200 -> 0.05 m (< min)
    assert math.isnan(depth[0]) and math.isnan(depth[1])
    # A negative parallax is a failed match, never "free space".
    assert math.isnan(depth[2]) and depth[3] == np.inf
    assert depth[4] == np.inf
    assert depth[5] == pytest.approx(0.5)
    assert depth[6] == -np.inf


def test_offset_decides_infinity_and_failed_matches():
    """With cx_l > cx_r, d == offset is at infinity and d < offset is invalid."""
    d = np.array([3.0, 5.0, 7.0], np.float32)
    depth = depth_from_disparity(d, 100.0, 0.1, principal_offset=5.0)
    assert math.isnan(depth[0]) and depth[1] == np.inf
    assert depth[2] == pytest.approx(5.0)


def test_bad_arguments():
    """Non-positive f*B and inverted limits are errors."""
    d = np.ones((2, 2), np.float32)
    with pytest.raises(ValueError):
        depth_from_disparity(d, 0.0, 0.1)
    with pytest.raises(ValueError):
        depth_from_disparity(d, 100.0, 0.1, min_depth=5.0, max_depth=1.0)


def test_gating():
    """Pixels above the threshold (or with NaN uncertainty) become NaN."""
    depth = np.array([1.0, 2.0, np.inf, 4.0], np.float32)
    unc = np.array([0.1, 0.6, 0.2, np.nan], np.float32)
    out = gate_by_uncertainty(depth, unc, 0.5)
    assert out[0] == 1.0 and out[2] == np.inf
    assert np.isnan(out[1]) and np.isnan(out[3])
    np.testing.assert_array_equal(gate_by_uncertainty(depth[:3], unc[:3], 1.0), depth[:3])
    # A pixel exactly at the threshold is kept (<=), as the gating table counts it.
    at = gate_by_uncertainty(depth[:2], np.array([0.5, 0.5000001], np.float32), 0.5)
    assert at[0] == 1.0 and np.isnan(at[1])


def test_points_geometry():
    """X = (u - cx) Z / fx, Y = (v - cy) Z / fy; non-finite depth gives NaN points."""
    depth = np.full((3, 4), 2.0, np.float32)
    depth[0, 0], depth[1, 1] = np.nan, np.inf
    pts = points_from_depth(depth, fx=100.0, fy=50.0, cx=1.0, cy=1.0)
    assert pts.shape == (3, 4, 3)
    np.testing.assert_allclose(pts[2, 3], [(3 - 1) * 2 / 100, (2 - 1) * 2 / 50, 2.0])
    assert np.isnan(pts[0, 0]).all() and np.isnan(pts[1, 1]).all()


def test_pack_rgb():
    """PCL packing puts R in bits 16-23, G in 8-15, B in 0-7."""
    packed = pack_rgb(np.array([[[1, 2, 3]]], np.uint8))
    assert packed.dtype == np.float32
    assert int(packed.view(np.uint32)[0, 0]) == 0x010203
