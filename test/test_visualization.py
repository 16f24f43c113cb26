"""Tests of the colourised previews."""

import cv2
from dr_stereo_ros import visualization as vis
import numpy as np
import pytest


def _colormap_entry(colormap: int, index: int) -> np.ndarray:
    return cv2.applyColorMap(np.array([[index]], np.uint8), colormap)[0, 0, ::-1]


def test_disparity_endpoints_and_invalid_pixels():
    disp = np.array([[0.0, 10.0, 5.0, np.nan, np.inf, -np.inf, 20.0]])
    rgb = vis.colourize_disparity(disp, vmin=0.0, vmax=10.0)
    assert rgb.shape == (1, 7, 3) and rgb.dtype == np.uint8
    np.testing.assert_array_equal(rgb[0, 0], _colormap_entry(cv2.COLORMAP_TURBO, 0))
    np.testing.assert_array_equal(rgb[0, 1], _colormap_entry(cv2.COLORMAP_TURBO, 255))
    np.testing.assert_array_equal(rgb[0, 2], _colormap_entry(cv2.COLORMAP_TURBO, 128))
    np.testing.assert_array_equal(rgb[0, 3:6], 0)
    np.testing.assert_array_equal(rgb[0, 6], rgb[0, 1])  # clipped to vmax
    # Default range: the finite min and max.
    auto = vis.colourize_disparity(np.array([[2.0, 4.0, np.nan]]))
    np.testing.assert_array_equal(auto[0, 1], _colormap_entry(cv2.COLORMAP_TURBO, 255))
    # Red (near) at the top, blue (far) at the bottom, as RGB.
    assert rgb[0, 1, 0] > rgb[0, 1, 2] and rgb[0, 0, 2] > rgb[0, 0, 0]


def test_uncertainty_uses_a_fixed_zero_to_one_scale():
    rgb = vis.colourize_uncertainty(np.array([[0.0, 1.0, 2.0, np.nan]]))
    np.testing.assert_array_equal(rgb[0, 0], _colormap_entry(cv2.COLORMAP_VIRIDIS, 0))
    np.testing.assert_array_equal(rgb[0, 1], _colormap_entry(cv2.COLORMAP_VIRIDIS, 255))
    np.testing.assert_array_equal(rgb[0, 2], rgb[0, 1])
    np.testing.assert_array_equal(rgb[0, 3], 0)
    assert rgb[0, 0].any()  # u = 0 is not black, so it differs from invalid


def test_depth_near_is_red_and_out_of_range_is_black():
    rgb = vis.colourize_depth(np.array([[0.5, 10.0, np.inf, -np.inf, np.nan]]), 0.5, 10.0)
    np.testing.assert_array_equal(rgb[0, 0], _colormap_entry(cv2.COLORMAP_TURBO, 255))
    np.testing.assert_array_equal(rgb[0, 1], _colormap_entry(cv2.COLORMAP_TURBO, 0))
    np.testing.assert_array_equal(rgb[0, 2:], 0)
    with pytest.raises(ValueError):
        vis.colourize_depth(np.ones((2, 2)), 5.0, 1.0)


def test_error_map_shows_holes_as_maximum_and_no_ground_truth_black():
    err = np.array([[0.0, 8.0, np.nan, np.nan]])
    valid = np.array([[True, True, True, False]])
    rgb = vis.colourize_error(err, 8.0, valid)
    np.testing.assert_array_equal(rgb[0, 0], _colormap_entry(cv2.COLORMAP_TURBO, 0))
    np.testing.assert_array_equal(rgb[0, 2], rgb[0, 1])
    np.testing.assert_array_equal(rgb[0, 3], 0)


def test_side_by_side_and_png_round_trip(tmp_path):
    a = np.full((20, 30, 3), 200, np.uint8)
    b = np.full((10, 15), 50, np.uint8)  # gray, resized to a's size
    panel = vis.side_by_side([a, b], ['left', 'gray'], gap=2)
    header = panel.shape[0] - 20
    assert header >= 14 and panel.shape[1] == 62
    np.testing.assert_array_equal(panel[header:, :30], 200)
    np.testing.assert_array_equal(panel[header:, 32:], 50)
    np.testing.assert_array_equal(panel[:, 30:32], 0)
    assert panel[:header, :30].max() > 0  # the label was drawn
    grid = vis.side_by_side([a, a, a], columns=2, gap=0)
    assert grid.shape == (40, 60, 3)
    rgb = np.zeros((3, 4, 3), np.uint8)
    rgb[..., 0] = 255  # pure red must stay red on disk (RGB, not BGR)
    path = vis.write_png(tmp_path / 'sub' / 'red.png', rgb)
    back = cv2.imread(str(path))[..., ::-1]
    np.testing.assert_array_equal(back, rgb)
    with pytest.raises(ValueError):
        vis.side_by_side([a], ['x', 'y'])
