"""
Rectified stereo geometry: one calibration type, disparity to depth and to points.

Depth is float32 metres along the optical axis (REP 117/118): NaN no valid measurement
(non-finite or negative adjusted disparity), +Inf out of range (adjusted disparity 0 or
beyond ``max_depth``), -Inf too close (below ``min_depth``).
"""

from __future__ import annotations

from dataclasses import dataclass
import math

import numpy as np


@dataclass(frozen=True)
class StereoCalibration:
    """
    Pinhole calibration of a rectified pair, in pixels of its images; depth ``fx B / (d + doffs)``.

    :ivar fx: focal length in x (px), > 0; ``fy`` in y.
    :ivar cx_left: principal point x of the left camera (px); ``cx_right`` of the right.
    :ivar cy: principal point y of both cameras (px).
    :ivar baseline: distance between the optical centres (m), > 0.
    :ivar width: image width (px), >= 1; ``height`` likewise.
    :raises ValueError: for fx, fy or baseline <= 0 or an empty size.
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

    @classmethod
    def from_projections(cls, p_left: np.ndarray, p_right: np.ndarray,
                         width: int, height: int) -> StereoCalibration:
        """
        Return the calibration of two rectified 3x4 projection matrices (12 values each).

        fx and ``B = -P_r[0, 3] / P_r[0, 0]`` come from the right P, fy and cy from the left;
        ValueError for another size.
        """
        p_l, p_r = (np.asarray(p, dtype=np.float64).reshape(-1) for p in (p_left, p_right))
        if p_l.size != 12 or p_r.size != 12:
            msg = f'projection matrices need 12 values, got {p_l.size} and {p_r.size}'
            raise ValueError(msg)
        p_l, p_r = p_l.reshape(3, 4), p_r.reshape(3, 4)
        fx = float(p_r[0, 0])
        baseline = -float(p_r[0, 3]) / fx if fx else 0.0
        return cls(fx=fx, fy=float(p_l[1, 1]), cx_left=float(p_l[0, 2]),
                   cx_right=float(p_r[0, 2]), cy=float(p_l[1, 2]), baseline=baseline,
                   width=int(width), height=int(height))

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
        """Return the 3x3 camera matrix K of the 'left' or 'right' camera (else ValueError)."""
        cx = self._cx(side)
        return np.array([[self.fx, 0.0, cx], [0.0, self.fy, self.cy], [0.0, 0.0, 1.0]])

    def projection(self, side: str = 'left') -> np.ndarray:
        """Return the 3x4 CameraInfo P of the 'left' or 'right' camera (right: P[0, 3] = -fx B)."""
        p = np.zeros((3, 4))
        p[:, :3] = self.intrinsics(side)
        if side == 'right':
            p[0, 3] = -self.focal_baseline
        return p

    def depth_from_disparity(self, disparity: np.ndarray) -> np.ndarray:
        """Return depth in metres, ``fx * B / (d + doffs)``, NaN where not finite (no +/-Inf)."""
        depth = depth_from_disparity(disparity, self.fx, self.baseline,
                                     principal_offset=self.principal_offset)
        depth[~np.isfinite(depth)] = np.nan
        return depth

    def scaled(self, factor: float) -> StereoCalibration:
        """Return the calibration of the images resized by ``factor`` (> 0, else ValueError)."""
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


def depth_from_disparity(disparity: np.ndarray, focal_length: float, baseline: float, *,
                         principal_offset: float = 0.0, min_depth: float = 0.0,
                         max_depth: float = math.inf) -> np.ndarray:
    """
    Return Z = f*B / (d - (cx_l - cx_r)) in metres as float32, with REP 117 special values.

    :param disparity: (H, W) disparity x_l - x_r in px; NaN/Inf are invalid.
    :param principal_offset: cx_l - cx_r in px (0 for an already adjusted disparity).
    :param min_depth: depths below this become -Inf (0 disables); ``max_depth``: +Inf.
    :raises ValueError: on a non-positive f*B or inconsistent limits.
    """
    focal_baseline = float(focal_length) * float(baseline)
    if not focal_baseline > 0:
        msg = f'f*B must be > 0, got f={focal_length} B={baseline}'
        raise ValueError(msg)
    if min_depth < 0 or max_depth <= min_depth:
        msg = f'need 0 <= min_depth < max_depth, got {min_depth} and {max_depth}'
        raise ValueError(msg)
    d = np.asarray(disparity, dtype=np.float64) - float(principal_offset)
    valid = np.isfinite(d)
    positive = valid & (d > 0)
    depth = np.full(d.shape, np.nan, dtype=np.float64)
    depth[valid & (d == 0)] = np.inf
    depth[positive] = focal_baseline / d[positive]
    with np.errstate(invalid='ignore'):
        depth[positive & (depth > max_depth)] = np.inf
        depth[positive & (depth < min_depth)] = -np.inf
    return depth.astype(np.float32)


def points_from_depth(depth: np.ndarray, fx: float, fy: float, cx: float,
                      cy: float) -> np.ndarray:
    """Return the organised (H, W, 3) float32 cloud in the optical frame; NaN for bad depth."""
    height, width = depth.shape
    z = np.where(np.isfinite(depth), depth, np.nan).astype(np.float32)
    u = (np.arange(width, dtype=np.float32) - np.float32(cx)) / np.float32(fx)
    v = (np.arange(height, dtype=np.float32) - np.float32(cy)) / np.float32(fy)
    points = np.empty((height, width, 3), dtype=np.float32)
    points[..., 0] = z * u[None, :]
    points[..., 1] = z * v[:, None]
    points[..., 2] = z
    return points
