"""Rectified stereo calibration: the pinhole geometry of a pair, and reading it from CameraInfo."""

from __future__ import annotations

from dataclasses import dataclass
import math
from typing import Any, Tuple

import numpy as np

from .depth import depth_from_disparity
from .errors import InputError, Reason

#: Relative difference allowed between the two cameras' fx, fy and cy.
RECTIFIED_TOLERANCE = 1e-3


@dataclass(frozen=True)
class StereoCalibration:
    """
    Pinhole calibration of a rectified stereo pair (pixels of the images it describes).

    The principal points may differ in x (Middlebury's ``doffs = cx_right - cx_left``),
    so depth is ``Z = fx * B / (d + doffs)``, not ``fx * B / d``. Read from two
    CameraInfos (:func:`stereo_calibration`) the values come from the projection
    matrices P, as in stereo_image_proc.

    :ivar fx: focal length in x (px) of both cameras, > 0; the right camera's P[0].
    :ivar fy: focal length in y (px) of both cameras, > 0; the left camera's P[5].
    :ivar cx_left: principal point x of the left camera (px), P_l[2].
    :ivar cx_right: principal point x of the right camera (px), P_r[2].
    :ivar cy: principal point y of both cameras (px), P_l[6].
    :ivar baseline: distance between the optical centres (m), > 0;
        B = -P_r[3] / P_r[0].
    :ivar width: image width (px), >= 1.
    :ivar height: image height (px), >= 1.
    :raises ValueError: on construction with fx, fy or baseline <= 0 or an empty size.
    """

    fx: float
    fy: float
    cx_left: float
    cx_right: float
    cy: float
    baseline: float
    width: int
    height: int

    def __post_init__(self) -> None:
        """Reject impossible values."""
        if self.fx <= 0 or self.fy <= 0 or self.baseline <= 0:
            msg = f'fx, fy and baseline must be > 0, got {self.fx}, {self.fy}, {self.baseline}'
            raise ValueError(msg)
        if self.width < 1 or self.height < 1:
            msg = f'image size must be positive, got {self.width}x{self.height}'
            raise ValueError(msg)

    @property
    def principal_offset(self) -> float:
        """Return cx_l - cx_r, subtracted from x_l - x_r to get Z = f*B/d."""
        return self.cx_left - self.cx_right

    @property
    def doffs(self) -> float:
        """Return ``cx_right - cx_left`` in pixels (Middlebury's doffs, -principal_offset)."""
        return self.cx_right - self.cx_left

    @property
    def focal_baseline(self) -> float:
        """Return f*B in pixel-metres."""
        return self.fx * self.baseline

    def intrinsics(self, side: str = 'left') -> np.ndarray:
        """
        Return the 3x3 camera matrix K of one camera.

        :param side: 'left' or 'right'.
        :raises ValueError: for another side.
        """
        cx = self._cx(side)
        return np.array([[self.fx, 0.0, cx], [0.0, self.fy, self.cy], [0.0, 0.0, 1.0]])

    def projection(self, side: str = 'left') -> np.ndarray:
        """
        Return the 3x4 projection matrix P as in sensor_msgs/CameraInfo.

        The right camera has ``P[0, 3] = -fx * baseline``.

        :param side: 'left' or 'right'.
        :raises ValueError: for another side.
        """
        p = np.zeros((3, 4))
        p[:, :3] = self.intrinsics(side)
        if side == 'right':
            p[0, 3] = -self.focal_baseline
        return p

    def depth_from_disparity(self, disparity: np.ndarray) -> np.ndarray:
        """
        Return depth in metres, ``fx * B / (d + doffs)``; NaN where undefined.

        Unlike the node's depth output there is no 'out of range' here (ground
        truth): REP 117's +/-Inf become NaN.

        :param disparity: (H, W) disparity in px; non-finite marks invalid pixels.
        """
        depth = depth_from_disparity(disparity, self.fx, self.baseline,
                                     principal_offset=self.principal_offset)
        depth[~np.isfinite(depth)] = np.nan
        return depth

    def scaled(self, factor: float) -> StereoCalibration:
        """
        Return the calibration of the images resized by ``factor``.

        :param factor: resize factor (> 0), e.g. 0.5 for half size.
        :raises ValueError: for a non-positive factor.
        """
        if factor <= 0:
            msg = f'factor must be > 0, got {factor}'
            raise ValueError(msg)
        # Pixel centres at integer coordinates: x' = (x + 0.5) * factor - 0.5.
        cx_l, cx_r, cy = ((c + 0.5) * factor - 0.5
                          for c in (self.cx_left, self.cx_right, self.cy))
        return StereoCalibration(
            self.fx * factor, self.fy * factor, cx_l, cx_r, cy, self.baseline,
            max(1, round(self.width * factor)), max(1, round(self.height * factor)))

    def _cx(self, side: str) -> float:
        if side == 'left':
            return self.cx_left
        if side == 'right':
            return self.cx_right
        msg = f"side must be 'left' or 'right', got {side!r}"
        raise ValueError(msg)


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
    Return the P and the (height, width) of the images a CameraInfo describes.

    A CameraInfo holds the full-resolution calibration; ``binning_x/y`` (0 and 1 mean
    none) and a non-empty ``roi`` (in full-resolution pixels) say that the images are a
    binned window of it, as image_proc's crop_decimate publishes. P is adjusted as
    image_geometry does: cx and cy shifted by the ROI's offset, then the first row
    divided by binning_x and the second by binning_y (so the baseline -Tx/fx stays).

    :param info: CameraInfo, or any object with ``p``, ``width`` and ``height`` (and
        optionally ``binning_x``, ``binning_y`` and ``roi``).
    :raises InputError: fx_zero (P does not have 12 values), info_size_mismatch (an
        ROI outside the calibrated image, or with only one of width and height set).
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
    Build and check the calibration of a rectified pair.

    :param left_info: the left camera's CameraInfo (any object with ``p``,
        ``width``, ``height``).
    :param right_info: the right camera's CameraInfo.
    :param image_size: (height, width) of the images it must describe.
    :return: the calibration; its checks all pass (never a ValueError here).
    :raises InputError: camera_info_missing (an info is None), empty_image (an
        image size below 1x1), fx_zero (P has a zero, negative or non-finite focal
        length: camera not calibrated), zero_baseline, negative_baseline (left and
        right swapped), not_rectified (fx, fy or cy differ between the cameras),
        info_size_mismatch (the images an info describes, after its binning and ROI
        (see :func:`described_images`), differ in size from these).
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
    return StereoCalibration(fx=fx, fy=float(p_l[1, 1]), cx_left=float(p_l[0, 2]),
                             cx_right=float(p_r[0, 2]), cy=float(p_l[1, 2]),
                             baseline=baseline, width=int(image_size[1]),
                             height=int(image_size[0]))
