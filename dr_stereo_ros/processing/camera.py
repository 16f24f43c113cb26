"""Reading the :class:`~dr_stereo_ros.geometry.StereoCalibration` of a pair from CameraInfo."""

from __future__ import annotations

import math
from typing import Any, Tuple

import numpy as np

from .errors import InputError, Reason
from ..geometry import StereoCalibration

#: Relative difference allowed between the two cameras' fx, fy and cy.
RECTIFIED_TOLERANCE = 1e-3


def projection(info: Any) -> np.ndarray:
    """Return a CameraInfo's P as a (3, 4) float64 array."""
    p = np.asarray(info.p, dtype=np.float64).reshape(-1)
    if p.size != 12:
        msg = f'CameraInfo P has {p.size} values, expected 12'
        raise InputError(Reason.FX_ZERO, msg)
    return p.reshape(3, 4)


def info_size(info: Any) -> Tuple[int, int]:
    """Return (height, width) of a CameraInfo's full-resolution calibration."""
    return int(info.height), int(info.width)


def described_images(info: Any) -> Tuple[np.ndarray, Tuple[int, int]]:
    """
    Return the P and (height, width) of the images a CameraInfo describes (binning, ROI).

    :raises InputError: fx_zero (P without 12 values), info_size_mismatch (bad ROI).
    """
    p = projection(info).copy()
    height, width = info_size(info)
    bin_x = max(1, int(getattr(info, 'binning_x', 0) or 0))
    bin_y = max(1, int(getattr(info, 'binning_y', 0) or 0))
    roi = getattr(info, 'roi', None)
    roi_w = int(getattr(roi, 'width', 0) or 0)
    roi_h = int(getattr(roi, 'height', 0) or 0)
    if roi_w or roi_h:
        x0, y0 = int(roi.x_offset), int(roi.y_offset)
        if not (roi_w and roi_h) or x0 + roi_w > width or y0 + roi_h > height:
            msg = (f'camera_info roi {roi_w}x{roi_h} at ({x0}, {y0}) is not a window of '
                   f'its {width}x{height} calibration')
            raise InputError(Reason.INFO_SIZE_MISMATCH, msg)
        p[0, 2] -= x0
        p[1, 2] -= y0
        height, width = roi_h, roi_w
    p[0] /= bin_x
    p[1] /= bin_y
    return p, (height // bin_y, width // bin_x)


def stereo_calibration(left_info: Any, right_info: Any,
                       image_size: Tuple[int, int]) -> StereoCalibration:
    """
    Return the checked calibration of a rectified pair of ``image_size`` (height, width).

    :raises InputError: camera_info_missing, empty_image, fx_zero, zero_baseline,
        negative_baseline, not_rectified, info_size_mismatch.
    """
    if left_info is None or right_info is None:
        sides = (('left', left_info), ('right', right_info))
        missing = ' and '.join(name for name, info in sides if info is None)
        msg = f'no {missing} camera_info for this image pair; depth is skipped'
        raise InputError(Reason.CAMERA_INFO_MISSING, msg)
    if min(image_size) < 1:
        msg = f'images are {image_size[1]}x{image_size[0]}: no calibration for empty images'
        raise InputError(Reason.EMPTY_IMAGE, msg)
    (p_l, size_l), (p_r, size_r) = described_images(left_info), described_images(right_info)
    for name, p in (('left', p_l), ('right', p_r)):
        if not np.all(np.isfinite(p)) or p[0, 0] == 0.0 or p[1, 1] == 0.0:
            msg = (f'{name} camera_info has focal length fx={p[0, 0]:g} fy={p[1, 1]:g} in '
                   'P: the camera is not calibrated (P must be the rectified projection)')
            raise InputError(Reason.FX_ZERO, msg)
        if p[0, 0] < 0 or p[1, 1] < 0:
            msg = (f'{name} camera_info has a negative focal length fx={p[0, 0]:g} '
                   f'fy={p[1, 1]:g} in P: a rectified projection has fx, fy > 0')
            raise InputError(Reason.FX_ZERO, msg)
    fx = float(p_r[0, 0])
    baseline = -float(p_r[0, 3]) / fx
    if abs(baseline) < 1e-9:
        msg = ('right camera_info has P[3] = -fx*B = 0: zero baseline, so depth is '
               'undefined (P[3] of the right camera must hold -fx times the baseline)')
        raise InputError(Reason.ZERO_BASELINE, msg)
    if baseline < 0:
        msg = (f'baseline -P_r[3]/P_r[0] = {baseline:g} m is negative: left and right '
               'cameras look swapped (remap left/ and right/)')
        raise InputError(Reason.NEGATIVE_BASELINE, msg)
    for label, a, b in (('fx', p_l[0, 0], p_r[0, 0]), ('fy', p_l[1, 1], p_r[1, 1]),
                        ('cy', p_l[1, 2], p_r[1, 2])):
        if not math.isclose(a, b, rel_tol=RECTIFIED_TOLERANCE, abs_tol=1e-6):
            msg = (f'{label} differs between left ({a:g}) and right ({b:g}) P: the '
                   'images are not a rectified pair')
            raise InputError(Reason.NOT_RECTIFIED, msg)
    for name, info, size in (('left', left_info, size_l), ('right', right_info, size_r)):
        if size != tuple(image_size):
            full = info_size(info)
            window = ('' if size == full else
                      f' (its {full[1]}x{full[0]} calibration after binning and roi)')
            msg = (f'{name} camera_info describes {size[1]}x{size[0]} images{window} but '
                   f'the images are {image_size[1]}x{image_size[0]}')
            raise InputError(Reason.INFO_SIZE_MISMATCH, msg)
    return StereoCalibration.from_projections(p_l, p_r, width=int(image_size[1]),
                                              height=int(image_size[0]))
