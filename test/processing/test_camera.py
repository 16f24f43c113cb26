"""Tests of reading the stereo calibration from two CameraInfos."""

import dataclasses

from dr_stereo_ros import processing
from dr_stereo_ros.geometry import StereoCalibration
from dr_stereo_ros.processing.camera import stereo_calibration
from dr_stereo_ros.processing.errors import InputError, Reason
from dr_stereo_ros.processing.messages import MessageClasses
import numpy as np
import pytest
from rosbags.typesys import get_typestore, Stores
from stereo_messages import camera_info, MOTORCYCLE_B, MOTORCYCLE_DOFFS, MOTORCYCLE_F
from stereo_messages import motorcycle_infos

CLASSES = MessageClasses.from_typestore(get_typestore(Stores.ROS2_JAZZY))


def test_motorcycle_calibration():
    """f, B, principal points and the offset come from P as docs/node.md (Depth) says."""
    left, right = motorcycle_infos(CLASSES, 64, 96, cx_left=50.0)
    calib = stereo_calibration(left, right, (64, 96))
    assert calib.fx == pytest.approx(MOTORCYCLE_F)
    assert calib.baseline == pytest.approx(MOTORCYCLE_B, rel=1e-12)
    assert calib.cx_left == 50.0 and calib.cx_right == pytest.approx(50.0 + MOTORCYCLE_DOFFS)
    assert calib.principal_offset == pytest.approx(-MOTORCYCLE_DOFFS)
    assert calib.focal_baseline == pytest.approx(MOTORCYCLE_F * MOTORCYCLE_B)
    assert (calib.width, calib.height) == (96, 64)


def test_one_calibration_type_for_the_node_and_the_evaluation():
    """The node reads the geometry layer's one calibration type (also processing's name)."""
    assert processing.StereoCalibration is StereoCalibration


def test_calibration_from_infos_round_trips_through_projection():
    """P of each side rebuilt from the calibration equals the CameraInfo's P."""
    left, right = motorcycle_infos(CLASSES, 64, 96, cx_left=50.0)
    calib = stereo_calibration(left, right, (64, 96))
    np.testing.assert_allclose(calib.projection('left').reshape(-1), left.p)
    np.testing.assert_allclose(calib.projection('right').reshape(-1), right.p, rtol=1e-12)
    assert calib.doffs == pytest.approx(MOTORCYCLE_DOFFS)
    # Z = f * B / (d + doffs): a disparity of 100 - doffs px is f * B / 100 m.
    depth = calib.depth_from_disparity(np.array([[100.0 - MOTORCYCLE_DOFFS, 0.0]]))
    assert depth[0, 0] == pytest.approx(MOTORCYCLE_F * MOTORCYCLE_B / 100.0)
    assert depth[0, 1] == pytest.approx(MOTORCYCLE_F * MOTORCYCLE_B / MOTORCYCLE_DOFFS)


def _expect(reason, left, right, size=(64, 96)):
    with pytest.raises(InputError) as info:
        stereo_calibration(left, right, size)
    assert info.value.reason is reason
    return str(info.value)


def test_missing_info():
    """A None info is camera_info_missing and names the side."""
    left, _ = motorcycle_infos(CLASSES, 64, 96)
    assert 'right' in _expect(Reason.CAMERA_INFO_MISSING, left, None)
    assert 'left and right' in _expect(Reason.CAMERA_INFO_MISSING, None, None)


def test_uncalibrated_and_bad_baselines():
    """Refuse fx = 0 (all-zero P), zero and negative baselines."""
    left, right = motorcycle_infos(CLASSES, 64, 96)
    zero = camera_info(CLASSES, 64, 96, fx=0.0)
    _expect(Reason.FX_ZERO, zero, right)
    _expect(Reason.FX_ZERO, left, zero)
    no_baseline = camera_info(CLASSES, 64, 96, cx=40.0 + MOTORCYCLE_DOFFS)
    _expect(Reason.ZERO_BASELINE, left, no_baseline)
    swapped = camera_info(CLASSES, 64, 96, tx=+MOTORCYCLE_F * MOTORCYCLE_B)
    assert 'swapped' in _expect(Reason.NEGATIVE_BASELINE, left, swapped)
    nan = camera_info(CLASSES, 64, 96)
    nan.p[0] = np.nan
    _expect(Reason.FX_ZERO, nan, right)


def test_negative_focal_length_is_an_input_error():
    """A negative fx or fy in P is fx_zero, before the calibration is built."""
    left, right = motorcycle_infos(CLASSES, 64, 96)
    # Both cameras mirrored with a matching P[3]: B = -P_r[3] / P_r[0] would be > 0.
    sides = ((40.0, 0.0), (40.0 + MOTORCYCLE_DOFFS, MOTORCYCLE_F * MOTORCYCLE_B))
    mirrored = [camera_info(CLASSES, 64, 96, fx=-MOTORCYCLE_F, cx=cx, tx=tx) for cx, tx in sides]
    assert 'negative focal length' in _expect(Reason.FX_ZERO, *mirrored)
    flipped = camera_info(CLASSES, 64, 96)
    flipped.p[5] = -MOTORCYCLE_F
    assert 'left camera_info' in _expect(Reason.FX_ZERO, flipped, right)
    # Still an InputError when the image size is empty.
    _expect(Reason.EMPTY_IMAGE, left, right, size=(0, 96))


def test_not_rectified():
    """Different focal lengths or cy between the cameras are refused."""
    left, _ = motorcycle_infos(CLASSES, 64, 96)
    other_f = camera_info(CLASSES, 64, 96, fx=MOTORCYCLE_F * 1.01, tx=-200.0)
    _expect(Reason.NOT_RECTIFIED, left, other_f)
    other_cy = camera_info(CLASSES, 64, 96, cy=35.0, tx=-200.0)
    _expect(Reason.NOT_RECTIFIED, left, other_cy)


def test_size_mismatch():
    """An info whose size differs from the images is info_size_mismatch."""
    left, right = motorcycle_infos(CLASSES, 64, 96)
    assert '96x64' in _expect(Reason.INFO_SIZE_MISMATCH, left, right, size=(32, 48))
    small_left, _ = motorcycle_infos(CLASSES, 32, 48)
    _expect(Reason.INFO_SIZE_MISMATCH, small_left, right)


def test_binned_and_cropped_infos_describe_the_smaller_images():
    """Binning and roi (crop_decimate's output) shift and scale P as image_geometry does."""
    full = motorcycle_infos(CLASSES, 128, 192, cx_left=100.0)
    roi = CLASSES.region_of_interest(x_offset=8, y_offset=4, height=120, width=176,
                                     do_rectify=False)
    left, right = (dataclasses.replace(info, binning_x=2, binning_y=2, roi=roi)
                   for info in full)
    calib = stereo_calibration(left, right, (60, 88))
    assert (calib.fx, calib.fy) == pytest.approx((MOTORCYCLE_F / 2, MOTORCYCLE_F / 2))
    assert calib.cx_left == pytest.approx((100.0 - 8) / 2)
    assert calib.cx_right == pytest.approx((100.0 + MOTORCYCLE_DOFFS - 8) / 2)
    assert calib.cy == pytest.approx((30.0 - 4) / 2)
    assert calib.baseline == pytest.approx(MOTORCYCLE_B, rel=1e-12)
    assert (calib.width, calib.height) == (88, 60)
    # Binning alone, the default roi (all zero): half the full size.
    halves = [dataclasses.replace(info, binning_x=2, binning_y=2) for info in full]
    assert stereo_calibration(*halves, (64, 96)).cx_left == pytest.approx(50.0)
    message = _expect(Reason.INFO_SIZE_MISMATCH, left, right, size=(128, 192))
    assert ('left camera_info describes 88x60 images (its 192x128 calibration after '
            'binning and roi)') in message
    outside = CLASSES.region_of_interest(x_offset=100, y_offset=0, height=10, width=100,
                                         do_rectify=False)
    message = _expect(Reason.INFO_SIZE_MISMATCH, full[0],
                      dataclasses.replace(full[1], roi=outside), size=(10, 100))
    assert 'roi 100x10 at (100, 0) is not a window of its 192x128 calibration' in message
