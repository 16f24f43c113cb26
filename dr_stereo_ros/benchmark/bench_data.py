"""
The benchmark's images: the Motorcycle pair at full size, cropped or resized.

``WxH`` inside the pair is a crop (left-anchored, centred vertically, with GT);
a larger size is a resize without ground truth.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from typing import Optional, Tuple

import cv2
import numpy as np

from ..data.motorcycle import load_motorcycle
from ..data.pair import StereoPair
from ..geometry import StereoCalibration

FULL = 'motorcycle'


@dataclass(frozen=True)
class BenchImage:
    """
    One input pair of the benchmark.

    :ivar name: its size spec; ``method``: 'full', 'crop' or 'resize'.
    :ivar left: (H, W, 3) uint8 RGB; ``right`` the same.
    :ivar disparity: (H, W) float32 GT (NaN invalid) and ``valid`` its mask, or None.
    :ivar calibration: the pinhole calibration of these pixels.
    """

    name: str
    method: str
    left: np.ndarray
    right: np.ndarray
    disparity: Optional[np.ndarray]
    valid: Optional[np.ndarray]
    calibration: StereoCalibration

    @property
    def size(self) -> Tuple[int, int]:
        """Return (height, width)."""
        return self.left.shape[0], self.left.shape[1]

    @property
    def has_ground_truth(self) -> bool:
        """Return True when the accuracy can be measured on this pair."""
        return self.disparity is not None


def parse_size(spec: str) -> Optional[Tuple[int, int]]:
    """Return (height, width) of a ``WxH`` spec, None for 'motorcycle'; else ValueError."""
    spec = spec.strip().lower()
    if spec == FULL:
        return None
    parts = spec.split('x')
    if len(parts) != 2 or not all(p.isdigit() for p in parts):
        msg = f"size must be 'motorcycle' or WxH (e.g. 640x480), got {spec!r}"
        raise ValueError(msg)
    width, height = int(parts[0]), int(parts[1])
    if width < 1 or height < 1:
        msg = f'size must be positive, got {spec!r}'
        raise ValueError(msg)
    return height, width


def bench_image(spec: str, pair: Optional[StereoPair] = None) -> BenchImage:
    """Return the Motorcycle ``pair`` (None: loaded) at the size ``spec`` names."""
    size = parse_size(spec)
    pair = load_motorcycle() if pair is None else pair
    calibration = pair.calibration
    full_h, full_w = pair.size
    if size is None:
        return BenchImage(FULL, 'full', pair.left, pair.right, pair.disparity, pair.valid,
                          calibration)
    height, width = size
    name = f'{width}x{height}'
    if height <= full_h and width <= full_w:
        top = (full_h - height) // 2
        rows, cols = slice(top, top + height), slice(0, width)
        cropped = replace(calibration, cy=calibration.cy - top, width=width, height=height)
        return BenchImage(name, 'crop', np.ascontiguousarray(pair.left[rows, cols]),
                          np.ascontiguousarray(pair.right[rows, cols]),
                          np.ascontiguousarray(pair.disparity[rows, cols]),
                          np.ascontiguousarray(pair.valid[rows, cols]), cropped)
    sx, sy = width / full_w, height / full_h
    scaled = replace(calibration, fx=calibration.fx * sx, fy=calibration.fy * sy,
                     cx_left=calibration.cx_left * sx, cx_right=calibration.cx_right * sx,
                     cy=calibration.cy * sy, width=width, height=height)
    left = cv2.resize(pair.left, (width, height), interpolation=cv2.INTER_LINEAR)
    right = cv2.resize(pair.right, (width, height), interpolation=cv2.INTER_LINEAR)
    return BenchImage(name, 'resize', left, right, None, None, scaled)
