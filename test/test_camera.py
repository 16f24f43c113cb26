"""Tests of the stereo calibration read from two CameraInfos."""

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
    """f, B, principal points and the offset come from P as DESIGN.md section 3 says."""
    left, right = motorcycle_infos(CLASSES, 64, 96, cx_left=50.0)
    calib = stereo_calibration(left, right, (64, 96))
    assert calib.fx == pytest.approx(MOTORCYCLE_F)
    assert calib.baseline == pytest.approx(MOTORCYCLE_B, rel=1e-12)
    assert calib.cx_left == 50.0 and calib.cx_right == pytest.approx(50.0 + MOTORCYCLE_DOFFS)
    assert calib.principal_offset == pytest.approx(-MOTORCYCLE_DOFFS)
    assert calib.focal_baseline == pytest.approx(MOTORCYCLE_F * MOTORCYCLE_B)
    assert (calib.width, calib.height) == (96, 64)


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
