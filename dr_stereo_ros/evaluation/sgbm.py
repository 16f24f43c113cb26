"""OpenCV SGBM, the baseline: float32 disparities in px, NaN where it gives no answer."""

from __future__ import annotations

from dataclasses import dataclass
import math
import time
from typing import Callable, Tuple

import cv2
import numpy as np

_MODES = {
    'sgbm': cv2.STEREO_SGBM_MODE_SGBM,
    'hh': cv2.STEREO_SGBM_MODE_HH,
    '3way': cv2.STEREO_SGBM_MODE_SGBM_3WAY,
    'hh4': cv2.STEREO_SGBM_MODE_HH4,
}


@dataclass(frozen=True)
class SGBMConfig:
    """
    StereoSGBM settings (P1 = 8*cn*b^2, P2 = 32*cn*b^2); OpenCV's names, in px.

    :ivar num_disparities: search range, rounded up to a multiple of 16.
    :ivar mode: 'sgbm', 'hh', '3way' or 'hh4'; ``grayscale``: match on gray images.
    :raises ValueError: for a range < 1, an even block size or an unknown mode.
    """

    num_disparities: int = 64
    block_size: int = 5
    min_disparity: int = 0
    uniqueness_ratio: int = 10
    speckle_window_size: int = 100
    speckle_range: int = 2
    disp12_max_diff: int = 1
    pre_filter_cap: int = 63
    mode: str = '3way'
    grayscale: bool = False

    def __post_init__(self) -> None:
        """Validate the settings."""
        if self.num_disparities < 1:
            msg = f'num_disparities must be >= 1, got {self.num_disparities}'
            raise ValueError(msg)
        if self.block_size < 1 or self.block_size % 2 == 0:
            msg = f'block_size must be odd and >= 1, got {self.block_size}'
            raise ValueError(msg)
        if self.mode not in _MODES:
            msg = f'mode must be one of {sorted(_MODES)}, got {self.mode!r}'
            raise ValueError(msg)

    @property
    def search_range(self) -> int:
        """Return num_disparities rounded up to a multiple of 16."""
        return round_up_disparities(self.num_disparities)


def round_up_disparities(value: float) -> int:
    """Return the smallest multiple of 16 that is >= ``value`` (and >= 16)."""
    return max(16, 16 * int(math.ceil(float(value) / 16.0)))


def disparities_for(gt: np.ndarray, minimum: int = 64) -> int:
    """Return a search range covering the finite ground truth ``gt`` (>= ``minimum``)."""
    finite = np.asarray(gt)[np.isfinite(gt)]
    top = float(finite.max()) if finite.size else 0.0
    return round_up_disparities(max(float(minimum), top))


class SGBMBaseline:
    """A configured StereoSGBM matcher."""

    def __init__(self, config: SGBMConfig = SGBMConfig()) -> None:
        """Build the OpenCV matcher."""
        self.config = config
        self._matchers = {}

    def compute(self, left: np.ndarray, right: np.ndarray) -> np.ndarray:
        """
        Return the left-view disparity of a rectified pair, NaN where invalid.

        :param left: (H, W, 3) uint8 RGB or (H, W) uint8; ``right`` the same.
        :raises ValueError: on mismatched or non-uint8 inputs.
        """
        left, right = self._prepare(left), self._prepare(right)
        if left.shape != right.shape:
            msg = f'left {left.shape} and right {right.shape} differ'
            raise ValueError(msg)
        channels = 1 if left.ndim == 2 else left.shape[2]
        raw = self._matcher(channels).compute(left, right)
        disparity = raw.astype(np.float32) / 16.0
        disparity[raw < self.config.min_disparity * 16] = np.nan
        return disparity

    def compute_timed(self, left: np.ndarray, right: np.ndarray) -> Tuple[np.ndarray, float]:
        """Return :meth:`compute`'s disparity and the milliseconds it took."""
        t0 = time.perf_counter()
        disparity = self.compute(left, right)
        return disparity, 1e3 * (time.perf_counter() - t0)

    def describe(self) -> str:
        """Return one line naming the settings."""
        c = self.config
        colour = 'gray' if c.grayscale else 'colour'
        return (f'OpenCV StereoSGBM {c.mode}, {c.search_range} disparities, block '
                f'{c.block_size}, {colour}')

    def _prepare(self, image: np.ndarray) -> np.ndarray:
        image = np.asarray(image)
        if image.dtype != np.uint8:
            msg = f'SGBM needs uint8 images, got {image.dtype}'
            raise ValueError(msg)
        if image.ndim == 3 and image.shape[2] == 1:
            image = image[..., 0]
        if self.config.grayscale and image.ndim == 3:
            image = cv2.cvtColor(image, cv2.COLOR_RGB2GRAY)
        return np.ascontiguousarray(image)

    def _matcher(self, channels: int):
        if channels not in self._matchers:
            c = self.config
            area = c.block_size * c.block_size
            self._matchers[channels] = cv2.StereoSGBM_create(
                minDisparity=c.min_disparity, numDisparities=c.search_range,
                blockSize=c.block_size, P1=8 * channels * area, P2=32 * channels * area,
                disp12MaxDiff=c.disp12_max_diff, preFilterCap=c.pre_filter_cap,
                uniquenessRatio=c.uniqueness_ratio,
                speckleWindowSize=c.speckle_window_size, speckleRange=c.speckle_range,
                mode=_MODES[c.mode])
        return self._matchers[channels]


def sgbm_disparity(left: np.ndarray, right: np.ndarray,
                   config: SGBMConfig = SGBMConfig()) -> np.ndarray:
    """Return SGBM's left-view disparity (float32 px, NaN invalid) for one pair."""
    return SGBMBaseline(config).compute(left, right)


def median_runtime_ms(function: Callable[[], object], repeats: int = 5,
                      warmup: int = 1) -> float:
    """Return the median ms of ``repeats`` (>= 1) calls of ``function()`` after ``warmup``."""
    if repeats < 1:
        msg = f'repeats must be >= 1, got {repeats}'
        raise ValueError(msg)
    for _ in range(max(0, warmup)):
        function()
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        function()
        times.append(1e3 * (time.perf_counter() - t0))
    return float(np.median(times))
