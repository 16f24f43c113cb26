"""Rectified stereo pairs with ground truth, and their pinhole calibration."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Dict, Optional

import numpy as np

from ..processing.depth import depth_from_disparity


@dataclass(frozen=True)
class StereoCalibration:
    """
    Pinhole calibration of a rectified stereo pair (pixels of the stored images).

    The principal points may differ in x (Middlebury's ``doffs = cx_right - cx_left``),
    so depth is ``Z = fx * B / (d + doffs)``, not ``fx * B / d``.

    :ivar fx: focal length in x (px), both cameras.
    :ivar fy: focal length in y (px), both cameras.
    :ivar cx_left: principal point x of the left camera (px).
    :ivar cx_right: principal point x of the right camera (px).
    :ivar cy: principal point y of both cameras (px).
    :ivar baseline: distance between the optical centres (m), > 0.
    :ivar width: image width (px).
    :ivar height: image height (px).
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
    def doffs(self) -> float:
        """Return ``cx_right - cx_left`` in pixels (Middlebury's doffs)."""
        return self.cx_right - self.cx_left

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
            p[0, 3] = -self.fx * self.baseline
        return p

    def depth_from_disparity(self, disparity: np.ndarray) -> np.ndarray:
        """
        Return depth in metres, ``fx * B / (d + doffs)``; NaN where undefined.

        :param disparity: (H, W) disparity in px; non-finite marks invalid pixels.
        """
        depth = depth_from_disparity(disparity, self.fx, self.baseline,
                                     principal_offset=self.cx_left - self.cx_right)
        # Ground truth has no 'out of range': REP 117's +/-Inf become undefined here.
        depth[~np.isfinite(depth)] = np.nan
        return depth

    def scaled(self, factor: float) -> 'StereoCalibration':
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


@dataclass(frozen=True)
class StereoPairWithGT:
    """
    A rectified pair with left-view ground-truth disparity.

    :ivar name: short identifier used in reports and file names.
    :ivar left: (H, W, 3) uint8 RGB left image.
    :ivar right: (H, W, 3) uint8 RGB right image.
    :ivar disparity: (H, W) float32 ground truth in px, NaN where unknown.
    :ivar valid: (H, W) bool, where the ground truth is defined.
    :ivar calibration: the pair's calibration, when known.
    :ivar metadata: free-form extras (dataset, file paths, ndisp, ...).
    """

    name: str
    left: np.ndarray
    right: np.ndarray
    disparity: np.ndarray
    valid: np.ndarray
    calibration: Optional[StereoCalibration] = None
    metadata: Dict[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        """Check shapes and dtypes so that metrics never see a malformed pair."""
        shape = self.disparity.shape
        if self.left.shape != self.right.shape or self.left.shape[:2] != shape:
            msg = (f'pair {self.name!r}: left {self.left.shape}, right {self.right.shape} '
                   f'and disparity {shape} do not match')
            raise ValueError(msg)
        if self.valid.shape != shape or self.valid.dtype != bool:
            msg = f'pair {self.name!r}: valid must be a bool array of shape {shape}'
            raise ValueError(msg)
        if self.left.dtype != np.uint8 or self.right.dtype != np.uint8:
            msg = f'pair {self.name!r}: images must be uint8'
            raise ValueError(msg)

    @property
    def size(self) -> tuple:
        """Return (height, width)."""
        return tuple(self.disparity.shape)
