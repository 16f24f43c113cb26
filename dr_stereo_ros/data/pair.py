"""A rectified stereo pair, with its ground truth and calibration when known."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Dict, Optional, Tuple

import numpy as np

from ..geometry import StereoCalibration


@dataclass(frozen=True)
class StereoPair:
    """
    A rectified pair, optionally with left-view ground-truth disparity.

    :ivar name: short identifier for reports and file names.
    :ivar left: (H, W, 3) uint8 RGB left image; ``right`` likewise.
    :ivar disparity: (H, W) float32 ground truth in px, NaN where unknown, or None.
    :ivar valid: (H, W) bool, where ground truth is defined (default: finite ``disparity``).
    :ivar calibration: the pair's calibration, when known.
    :ivar metadata: free-form extras (dataset, file paths, ndisp, ...).
    :raises ValueError: for images or ground truth that do not match.
    """

    name: str
    left: np.ndarray
    right: np.ndarray
    disparity: Optional[np.ndarray] = None
    valid: Optional[np.ndarray] = None
    calibration: Optional[StereoCalibration] = None
    metadata: Dict[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        """Check shapes and dtypes so that metrics never see a malformed pair."""
        if self.left.dtype != np.uint8 or self.right.dtype != np.uint8:
            msg = f'pair {self.name!r}: images must be uint8'
            raise ValueError(msg)
        shape = self.left.shape[:2]
        if self.left.shape != self.right.shape:
            msg = (f'pair {self.name!r}: left {self.left.shape} and right '
                   f'{self.right.shape} do not match')
            raise ValueError(msg)
        if self.disparity is None:
            if self.valid is not None:
                msg = f'pair {self.name!r}: a valid mask needs a ground-truth disparity'
                raise ValueError(msg)
            return
        if self.disparity.shape != shape:
            msg = (f'pair {self.name!r}: left {self.left.shape}, right {self.right.shape} '
                   f'and disparity {self.disparity.shape} do not match')
            raise ValueError(msg)
        if self.valid is None:
            object.__setattr__(self, 'valid', np.isfinite(self.disparity))
        if self.valid.shape != shape or self.valid.dtype != bool:
            msg = f'pair {self.name!r}: valid must be a bool array of shape {shape}'
            raise ValueError(msg)

    @property
    def size(self) -> Tuple[int, int]:
        """Return (height, width)."""
        return tuple(self.left.shape[:2])

    @property
    def has_ground_truth(self) -> bool:
        """Return whether the pair carries a ground-truth disparity."""
        return self.disparity is not None

    def require_ground_truth(self) -> StereoPair:
        """Return the pair itself if it has ground truth, else ValueError naming it."""
        if self.disparity is None:
            msg = f'pair {self.name!r} has no ground-truth disparity to score against'
            raise ValueError(msg)
        return self
