"""
Rectified stereo pairs with ground truth, and their pinhole calibration.

:class:`StereoCalibration` lives in the processing core (the node uses it too) and is
re-exported here for the evaluation code.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Dict, Optional

import numpy as np

from ..geometry import StereoCalibration

__all__ = ['StereoCalibration', 'StereoPairWithGT']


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
