"""Tests of the dataset file formats on tiny files written into tmp_path."""

import cv2
from dataset_files import MIDDLEBURY_CALIB
from dr_stereo_ros.data import formats
import numpy as np
import pytest


def test_pfm_round_trip_both_byte_orders_and_row_order(tmp_path):
    array = np.arange(12, dtype=np.float32).reshape(3, 4)
    array[0, 0] = np.inf
    for little in (True, False):
        path = formats.write_pfm(tmp_path / f'a{little}.pfm', array, little_endian=little)
        np.testing.assert_array_equal(formats.read_pfm(path), array)
    colour = np.random.default_rng(0).random((2, 3, 3)).astype(np.float32)
    np.testing.assert_array_equal(
        formats.read_pfm(formats.write_pfm(tmp_path / 'c.pfm', colour)), colour)
    # The file stores the bottom row first, little-endian for a negative scale.
    raw = (tmp_path / 'aTrue.pfm').read_bytes()
    assert raw.startswith(b'Pf\n4 3\n-1\n')
    first = np.frombuffer(raw[len(b'Pf\n4 3\n-1\n'):][:16], '<f4')
    np.testing.assert_array_equal(first, array[2])
    (tmp_path / 'bad.pfm').write_bytes(b'P6\n1 1\n255\n\x00\x00\x00')
    with pytest.raises(ValueError, match='not a PFM'):
        formats.read_pfm(tmp_path / 'bad.pfm')


def test_kitti_png_scaling_and_zero_is_invalid(tmp_path):
    disparity = np.array([[0.0, 1.5, 100.25], [np.nan, 255.99, 3.0]])
    path = formats.write_kitti_disparity(tmp_path / 'd.png', disparity)
    raw = cv2.imread(str(path), cv2.IMREAD_UNCHANGED)
    assert raw.dtype == np.uint16
    np.testing.assert_array_equal(raw, [[0, 384, 25664], [0, 65533, 768]])
    back, valid = formats.read_kitti_disparity(path)
    np.testing.assert_array_equal(valid, [[False, True, True], [False, True, True]])
    np.testing.assert_allclose(back[valid], [1.5, 100.25, 65533 / 256, 3.0])
    assert np.isnan(back[0, 0])


def test_middlebury_calibration_parsing(tmp_path):
    (tmp_path / 'calib.txt').write_text(MIDDLEBURY_CALIB)
    calib = formats.read_middlebury_calibration(tmp_path / 'calib.txt')
    assert calib.cam0[0, 0] == pytest.approx(3979.911)
    assert calib.cam1[0, 2] == pytest.approx(1369.115)
    assert (calib.width, calib.height, calib.ndisp) == (2964, 1988, 270)
    assert calib.doffs == pytest.approx(124.343) and calib.baseline == pytest.approx(193.001)
    assert calib.extras == {'isint': 0.0, 'vmin': 23.0, 'vmax': 245.0}
    stereo = calib.stereo_calibration()
    assert stereo.baseline == pytest.approx(0.193001)
    assert stereo.doffs == pytest.approx(124.343)
    # At quarter size this is the Motorcycle calibration of bags/README.md.
    assert stereo.fx / 4 == pytest.approx(994.978, abs=1e-3)
    (tmp_path / 'short.txt').write_text('cam0=[1 0 0; 0 1 0; 0 0 1]\n')
    with pytest.raises(ValueError, match='lacks'):
        formats.read_middlebury_calibration(tmp_path / 'short.txt')


def test_middlebury_doffs_gives_the_depth_middlebury_defines(tmp_path):
    """Z = baseline * f / (d + doffs) (Middlebury 2014), doffs taken from the file."""
    (tmp_path / 'calib.txt').write_text(MIDDLEBURY_CALIB)
    stereo = formats.read_middlebury_calibration(tmp_path / 'calib.txt').stereo_calibration()
    d = np.array([100.0, 250.0])
    expected = 0.193001 * 3979.911 / (d + 124.343)
    np.testing.assert_allclose(stereo.depth_from_disparity(d), expected, rtol=1e-6)
    # A file whose cam1 cx disagrees with doffs: depth still follows doffs.
    (tmp_path / 'odd.txt').write_text(MIDDLEBURY_CALIB.replace('1369.115', '1244.772'))
    odd = formats.read_middlebury_calibration(tmp_path / 'odd.txt').stereo_calibration()
    assert odd.doffs == pytest.approx(124.343)
    np.testing.assert_allclose(odd.depth_from_disparity(d), expected, rtol=1e-6)
