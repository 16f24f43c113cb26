"""Rectified stereo calibration from a left and a right CameraInfo."""

from __future__ import annotations

from dataclasses import dataclass
import math
from typing import Any, Tuple

import numpy as np

from .errors import InputError, Reason

#: Relative difference allowed between the two cameras' fx, fy and cy.
RECTIFIED_TOLERANCE = 1e-3


@dataclass(frozen=True)
class StereoCalibration:
    """
    Geometry of a rectified stereo pair, from the projection matrices P.

    :ivar fx: focal length in x (pixels), the right camera's P[0] as in
        stereo_image_proc.
    :ivar fy: focal length in y (pixels), the left camera's P[5].
    :ivar cx_left: principal point x of the left camera, P_l[2].
    :ivar cx_right: principal point x of the right camera, P_r[2].
    :ivar cy: principal point y, P_l[6].
    :ivar baseline: metres, B = -P_r[3] / P_r[0].
    :ivar width: image width the calibration is for.
    :ivar height: image height the calibration is for.
    """

    fx: float
    fy: float
    cx_left: float
    cx_right: float
    cy: float
    baseline: float
    width: int
    height: int

    @property
    def principal_offset(self) -> float:
        """Return cx_l - cx_r, subtracted from x_l - x_r to get Z = f*B/d."""
        return self.cx_left - self.cx_right

    @property
    def focal_baseline(self) -> float:
        """Return f*B in pixel-metres."""
        return self.fx * self.baseline


def projection(info: Any) -> np.ndarray:
    """Return a CameraInfo's P as a (3, 4) float64 array."""
    p = np.asarray(info.p, dtype=np.float64).reshape(-1)
    if p.size != 12:
        msg = f'CameraInfo P has {p.size} values, expected 12'
        raise InputError(Reason.FX_ZERO, msg)
    return p.reshape(3, 4)


def info_size(info: Any) -> Tuple[int, int]:
    """Return (height, width) of a CameraInfo."""
    return int(info.height), int(info.width)


def stereo_calibration(left_info: Any, right_info: Any,
                       image_size: Tuple[int, int]) -> StereoCalibration:
    """
    Build and check the calibration of a rectified pair.

    :param left_info: the left camera's CameraInfo (any object with ``p``,
        ``width``, ``height``).
    :param right_info: the right camera's CameraInfo.
    :param image_size: (height, width) of the images it must describe.
    :raises InputError: camera_info_missing (an info is None), fx_zero (P has a
        zero or non-finite focal length: camera not calibrated), zero_baseline,
        negative_baseline (left and right swapped), not_rectified (fx, fy or cy
        differ between the cameras), info_size_mismatch (info size differs from the
        images or from the other info).
    """
    if left_info is None or right_info is None:
        sides = (('left', left_info), ('right', right_info))
        missing = ' and '.join(name for name, info in sides if info is None)
        msg = f'no {missing} camera_info for this image pair; depth is skipped'
        raise InputError(Reason.CAMERA_INFO_MISSING, msg)
    p_l, p_r = projection(left_info), projection(right_info)
    for name, p in (('left', p_l), ('right', p_r)):
        if not np.all(np.isfinite(p)) or p[0, 0] == 0.0 or p[1, 1] == 0.0:
            msg = (f'{name} camera_info has focal length fx={p[0, 0]:g} fy={p[1, 1]:g} in '
                   'P: the camera is not calibrated (P must be the rectified projection)')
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
    sizes = {'left camera_info': info_size(left_info),
             'right camera_info': info_size(right_info)}
    for name, size in sizes.items():
        if size != tuple(image_size):
            binning = ''
            info = left_info if name.startswith('left') else right_info
            if int(getattr(info, 'binning_x', 0)) > 1 or int(getattr(info, 'binning_y', 0)) > 1:
                binning = ' (binning is not supported: publish info at image size)'
            msg = (f'{name} is {size[1]}x{size[0]} but the images are '
                   f'{image_size[1]}x{image_size[0]}{binning}')
            raise InputError(Reason.INFO_SIZE_MISMATCH, msg)
    return StereoCalibration(fx=fx, fy=float(p_l[1, 1]), cx_left=float(p_l[0, 2]),
                             cx_right=float(p_r[0, 2]), cy=float(p_l[1, 2]),
                             baseline=baseline, width=int(image_size[1]),
                             height=int(image_size[0]))
