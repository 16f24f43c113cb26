"""
Rectified stereo geometry: one calibration type, disparity to depth and to points.

This module sits at the bottom of the package (it imports nothing from it): the
node's processing core, training, evaluation and the dataset readers all use it.
Depth follows REP 117 and REP 118: float32 metres along the optical axis, and

- NaN: no valid measurement: a non-finite disparity, or a negative adjusted
  disparity d - (cx_l - cx_r) (a point beyond infinity is a failed match, and
  reporting it as +Inf would claim free space that was never observed).
- +Inf: out of range, farther than can be measured: an adjusted disparity of
  exactly 0 (at infinity) or a depth beyond ``max_depth``.
- -Inf: too close: a depth below ``min_depth``.
"""

from __future__ import annotations

from dataclasses import dataclass
import math

import numpy as np


@dataclass(frozen=True)
class StereoCalibration:
    """
    Pinhole calibration of a rectified stereo pair (pixels of the images it describes).

    The principal points may differ in x (Middlebury's ``doffs = cx_right - cx_left``),
    so depth is ``Z = fx * B / (d + doffs)``, not ``fx * B / d``. Built from two
    projection matrices (:meth:`from_projections`) the values come from P, as in
    stereo_image_proc.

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

    @classmethod
    def from_projections(cls, p_left: np.ndarray, p_right: np.ndarray,
                         width: int, height: int) -> StereoCalibration:
        """
        Return the calibration that two rectified 3x4 projection matrices describe.

        fx and the baseline come from the right camera's P (``B = -P_r[0, 3] /
        P_r[0, 0]``), fy and cy from the left one's, and each camera keeps its own
        cx (so ``doffs = P_r[0, 2] - P_l[0, 2]``).

        :param p_left: the left camera's P, (3, 4) or 12 values.
        :param p_right: the right camera's P.
        :param width: image width (px).
        :param height: image height (px).
        :raises ValueError: for a P that is not 12 values, and as the constructor does.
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


def depth_from_disparity(disparity: np.ndarray, focal_length: float, baseline: float, *,
                         principal_offset: float = 0.0, min_depth: float = 0.0,
                         max_depth: float = math.inf) -> np.ndarray:
    """
    Return Z = f*B / (d - (cx_l - cx_r)) as float32 with REP 117 special values.

    :param disparity: (H, W) disparity x_l - x_r in pixels; NaN/Inf are invalid.
    :param focal_length: f in pixels.
    :param baseline: B in metres (> 0).
    :param principal_offset: cx_l - cx_r in pixels (0 when the disparity is already
        adjusted, as in a stereo_msgs/DisparityImage).
    :param min_depth: depths below this become -Inf (0 disables).
    :param max_depth: depths above this become +Inf (inf disables).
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
    """
    Return the organised (H, W, 3) float32 cloud X, Y, Z in the optical frame.

    REP 103 optical frame: x right, y down, z forward. Pixels whose depth is not
    finite (NaN, +/-Inf) give NaN points.
    """
    height, width = depth.shape
    z = np.where(np.isfinite(depth), depth, np.nan).astype(np.float32)
    u = (np.arange(width, dtype=np.float32) - np.float32(cx)) / np.float32(fx)
    v = (np.arange(height, dtype=np.float32) - np.float32(cy)) / np.float32(fy)
    points = np.empty((height, width, 3), dtype=np.float32)
    points[..., 0] = z * u[None, :]
    points[..., 1] = z * v[:, None]
    points[..., 2] = z
    return points
