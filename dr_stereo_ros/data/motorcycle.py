"""The held-out real pair, Middlebury 2014 Motorcycle from scikit-image: evaluation only."""

from __future__ import annotations

import numpy as np

from .pair import StereoPair
from ..geometry import StereoCalibration

# Calibration of the quarter-resolution pair (skimage docstring; Middlebury calib / 4).
MOTORCYCLE_CALIBRATION = StereoCalibration(
    fx=994.978, fy=994.978, cx_left=311.193, cx_right=342.279, cy=254.877,
    baseline=0.193001, width=741, height=500)
MOTORCYCLE_SIZE = (500, 741)


def load_motorcycle() -> StereoPair:
    """Return 'motorcycle' (quarter size, NaN GT where unknown, calib); RuntimeError if changed."""
    from skimage import data as skdata  # lazy: scikit-image is slow to import

    left, right, disparity = skdata.stereo_motorcycle()
    if left.shape[:2] != MOTORCYCLE_SIZE or disparity.shape[:2] != MOTORCYCLE_SIZE:
        msg = (f'unexpected stereo_motorcycle size {left.shape} / {disparity.shape}; '
               f'expected {MOTORCYCLE_SIZE} (H, W)')
        raise RuntimeError(msg)
    disparity = np.asarray(disparity, np.float32)
    if disparity.ndim == 3:
        disparity = disparity[..., 0]
    valid = np.isfinite(disparity) & (disparity > 0)
    disparity = np.where(valid, disparity, np.nan).astype(np.float32)
    return StereoPair(
        'motorcycle', np.ascontiguousarray(left, np.uint8),
        np.ascontiguousarray(right, np.uint8), disparity, valid,
        calibration=MOTORCYCLE_CALIBRATION,
        metadata={'dataset': 'middlebury2014', 'scene': 'Motorcycle', 'scale': 0.25,
                  'source': 'skimage.data.stereo_motorcycle'})
