"""
Disparity to depth and points, following REP 117 and REP 118.

REP 118: depth is float32 metres along the optical axis. REP 117 special values:

- NaN: no valid measurement: a non-finite disparity, or a negative adjusted
  disparity d - (cx_l - cx_r) (a point beyond infinity is a failed match, and
  reporting it as +Inf would claim free space that was never observed).
- +Inf: out of range, farther than can be measured: an adjusted disparity of
  exactly 0 (at infinity) or a depth beyond ``max_depth``.
- -Inf: too close: a depth below ``min_depth``.
"""

from __future__ import annotations

import math

import numpy as np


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


def gate_by_uncertainty(depth: np.ndarray, uncertainty: np.ndarray,
                        threshold: float) -> np.ndarray:
    """
    Return a copy of ``depth`` with NaN wherever uncertainty exceeds ``threshold``.

    Non-finite uncertainties count as exceeding it.
    """
    if depth.shape != uncertainty.shape:
        msg = f'depth {depth.shape} and uncertainty {uncertainty.shape} differ in shape'
        raise ValueError(msg)
    with np.errstate(invalid='ignore'):
        keep = uncertainty <= threshold
    return np.where(keep, depth, np.float32(np.nan)).astype(np.float32)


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


def pack_rgb(rgb: np.ndarray) -> np.ndarray:
    """Pack (H, W, 3) uint8 RGB into PCL's float32 'rgb' field (0x00RRGGBB bits)."""
    rgb = rgb.astype(np.uint32)
    packed = (rgb[..., 0] << 16) | (rgb[..., 1] << 8) | rgb[..., 2]
    return packed.astype(np.uint32).view(np.float32)
