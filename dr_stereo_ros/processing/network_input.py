"""Turn a decoded stereo pair into the uint8 images the network takes."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Optional

import numpy as np

from .errors import InputError, Issue, Reason
from .messages import DecodedImage


@dataclass(frozen=True)
class NetworkPair:
    """
    A validated pair for ``estimate``: ``left``, ``right`` (H, W) or (H, W, 3) uint8.

    ``left_invalid``, ``right_invalid``: (H, W) bool non-finite input pixels, or None.
    """

    left: np.ndarray
    right: np.ndarray
    left_invalid: Optional[np.ndarray] = None
    right_invalid: Optional[np.ndarray] = None
    issue: Optional[Issue] = None

    @property
    def shape(self):
        """Return (height, width) of the pair."""
        return self.left.shape[:2]

    def left_rgb(self) -> np.ndarray:
        """Return the left image as (H, W, 3) uint8 RGB (mono replicated)."""
        if self.left.ndim == 2:
            return np.repeat(self.left[..., None], 3, axis=2)
        return self.left


def network_pair(left: DecodedImage, right: DecodedImage) -> NetworkPair:
    """
    Check two decoded images form a pair; return them as uint8 (one scale for both).

    :raises InputError: encoding_mismatch, size_mismatch, empty_image, non_finite_pixels.
    """
    if left.encoding != right.encoding:
        msg = (f'left image is {left.encoding} but right image is {right.encoding}; '
               'both cameras must publish the same encoding')
        raise InputError(Reason.ENCODING_MISMATCH, msg)
    if left.pixels.shape[:2] != right.pixels.shape[:2]:
        (lh, lw), (rh, rw) = left.pixels.shape[:2], right.pixels.shape[:2]
        msg = f'left image is {lw}x{lh} but right image is {rw}x{rh}'
        raise InputError(Reason.SIZE_MISMATCH, msg)
    if left.pixels.size == 0:
        raise InputError(Reason.EMPTY_IMAGE, 'images are empty')
    encoding = left.encoding
    if encoding == '32FC1':
        return _float_pair(left.pixels, right.pixels)
    if encoding == 'mono16':
        peak = max(int(left.pixels.max()), int(right.pixels.max()), 1)
        scale = 255.0 / peak
        return NetworkPair(_to_uint8(left.pixels * scale), _to_uint8(right.pixels * scale))
    return NetworkPair(_to_rgb_or_mono(left.pixels, encoding),
                       _to_rgb_or_mono(right.pixels, encoding))


def _to_rgb_or_mono(pixels: np.ndarray, encoding: str) -> np.ndarray:
    if encoding == 'mono8':
        return pixels
    if encoding in ('bgr8', 'bgra8'):
        return np.ascontiguousarray(pixels[..., 2::-1])
    return np.ascontiguousarray(pixels[..., :3])


def _to_uint8(values: np.ndarray) -> np.ndarray:
    return np.clip(np.rint(values), 0, 255).astype(np.uint8)


def _float_pair(left: np.ndarray, right: np.ndarray) -> NetworkPair:
    left_bad = ~np.isfinite(left)
    right_bad = ~np.isfinite(right)
    for name, bad in (('left', left_bad), ('right', right_bad)):
        if bad.all():
            msg = f'{name} image has no finite pixel (all NaN/Inf)'
            raise InputError(Reason.NON_FINITE_PIXELS, msg)
    finite = np.concatenate([left[~left_bad], right[~right_bad]])
    low, high = float(finite.min()), float(finite.max())
    scale = 255.0 / (high - low) if high > low else 0.0
    left8 = _to_uint8(np.where(left_bad, low, left).astype(np.float64) * scale - low * scale)
    right8 = _to_uint8(np.where(right_bad, low, right).astype(np.float64) * scale
                       - low * scale)
    count_l, count_r = int(left_bad.sum()), int(right_bad.sum())
    if count_l == 0 and count_r == 0:
        return NetworkPair(left8, right8)
    msg = (f'{count_l} left and {count_r} right pixels are NaN/Inf; their disparities '
           'are published as invalid')
    return NetworkPair(left8, right8, left_bad if count_l else None,
                       right_bad if count_r else None,
                       Issue(Reason.NON_FINITE_PIXELS, msg))
