"""Synthetic pairs through shifted cameras and textures, written as ``dr-stereo-adapt`` reads."""

from __future__ import annotations

from dataclasses import dataclass, replace
import enum
from pathlib import Path
from typing import List, Tuple, Union

import cv2
import numpy as np

from .config import SyntheticConfig
from .render import render_pair, SyntheticSample
from ..formats import write_pfm

PathLike = Union[str, Path]
RGB = Tuple[float, float, float]


class TextureFamily(enum.Enum):
    """Which textures the shifted scenes use (the generator's default mixes all)."""

    DEFAULT = 'default'          #: the training mix (mostly photographs)
    NOISE = 'noise'              #: multi-scale noise only, no photographs
    REPETITIVE = 'repetitive'    #: mostly stripes and checkerboards
    WEAK = 'weak'                #: many flat / gradient surfaces, low texture

    def probabilities(self) -> Tuple[float, float, float]:
        """Return (photo, textureless, repetitive) probabilities; the rest is noise."""
        return {
            TextureFamily.DEFAULT: (SyntheticConfig.photo_texture_prob,
                                    SyntheticConfig.textureless_prob,
                                    SyntheticConfig.repetitive_prob),
            TextureFamily.NOISE: (0.0, 0.0, 0.0),
            TextureFamily.REPETITIVE: (0.2, 0.1, 0.6),
            TextureFamily.WEAK: (0.3, 0.45, 0.05),
        }[self]


@dataclass(frozen=True)
class DomainShift:
    """
    A camera and scene change from training to deployment (defaults: docs/adaptation.md).

    Each view becomes ``255 * gain * (in / 255) ** gamma``, blurred, with Gaussian noise,
    quantised to uint8. ValueError for negative sigmas, non-positive gains or gammas.

    :ivar blur_sigma: Gaussian blur of both views (px, 0 = none).
    :ivar noise_sigma: sensor noise standard deviation (gray levels, 0 = none).
    :ivar left_gain: per-channel (R, G, B) gain of the left camera; ``right_gain`` likewise.
    :ivar left_gamma: gamma of the left camera (1 = linear); ``right_gamma`` likewise.
    :ivar textures: the scenes' :class:`TextureFamily`.
    """

    blur_sigma: float = 1.0
    noise_sigma: float = 3.0
    left_gain: RGB = (0.9, 0.9, 0.9)
    right_gain: RGB = (1.25, 1.15, 1.05)
    left_gamma: float = 1.35
    right_gamma: float = 0.75
    textures: TextureFamily = TextureFamily.DEFAULT

    def __post_init__(self) -> None:
        """Validate, so that a bad shift fails at construction."""
        if self.blur_sigma < 0 or self.noise_sigma < 0:
            msg = (f'blur_sigma and noise_sigma must be >= 0, got {self.blur_sigma} and '
                   f'{self.noise_sigma}')
            raise ValueError(msg)
        for name in ('left_gain', 'right_gain'):
            gain = getattr(self, name)
            if len(gain) != 3 or min(gain) <= 0:
                msg = f'{name} must be three positive gains (R, G, B), got {gain}'
                raise ValueError(msg)
        if self.left_gamma <= 0 or self.right_gamma <= 0:
            msg = f'gammas must be > 0, got {self.left_gamma} and {self.right_gamma}'
            raise ValueError(msg)

    @classmethod
    def none(cls) -> 'DomainShift':
        """Return the identity shift (default textures, no change to the views)."""
        return cls(blur_sigma=0.0, noise_sigma=0.0, left_gain=(1.0, 1.0, 1.0),
                   right_gain=(1.0, 1.0, 1.0), left_gamma=1.0, right_gamma=1.0,
                   textures=TextureFamily.DEFAULT)

    def generator_config(self, height: int, width: int, *,
                         max_disparity: float = 64.0) -> SyntheticConfig:
        """Return the generator settings of this shift's scenes (no built-in augmentation)."""
        photo, flat, periodic = self.textures.probabilities()
        return SyntheticConfig(height=height, width=width, max_disparity=max_disparity,
                               typical_max_disparity=max_disparity * 0.75,
                               photo_texture_prob=photo, textureless_prob=flat,
                               repetitive_prob=periodic, augment=False)


def apply_camera(image: np.ndarray, gain: RGB, gamma: float, blur_sigma: float,
                 noise_sigma: float, rng: np.random.Generator) -> np.ndarray:
    """Return an (H, W, 3) uint8 RGB view through the camera model (gamma, gain, blur, noise)."""
    levels = 255.0 * (np.arange(256) / 255.0) ** gamma
    lut = np.clip(np.rint(levels[:, None] * np.asarray(gain)[None, :]), 0, 255)
    out = cv2.LUT(image, lut.astype(np.uint8).reshape(256, 1, 3))
    if blur_sigma > 0:
        out = cv2.GaussianBlur(out, (0, 0), blur_sigma)
    if noise_sigma > 0:
        noisy = out.astype(np.float32) + rng.standard_normal(out.shape, np.float32) * noise_sigma
        out = np.clip(np.rint(noisy), 0, 255).astype(np.uint8)
    return out


def shift_sample(sample: SyntheticSample, shift: DomainShift, seed: int) -> SyntheticSample:
    """Return ``sample`` with its clean views shifted (same ground truth; noise seeded)."""
    rng = np.random.default_rng([int(seed), 0x5E1F7])
    left = apply_camera(sample.left_clean, shift.left_gain, shift.left_gamma,
                        shift.blur_sigma, shift.noise_sigma, rng)
    right = apply_camera(sample.right_clean, shift.right_gain, shift.right_gamma,
                         shift.blur_sigma, shift.noise_sigma, rng)
    return replace(sample, left=left, right=right)


def render_shifted(shift: DomainShift, seed: int, index: int, *, height: int = 256,
                   width: int = 320, max_disparity: float = 64.0) -> SyntheticSample:
    """Render pair ``index`` of the shifted data set ``seed``, deterministically."""
    config = shift.generator_config(height, width, max_disparity=max_disparity)
    sample = render_pair(np.random.default_rng([int(seed), int(index)]), config)
    return shift_sample(sample, shift, seed=int(seed) * 100_003 + int(index))


def write_shifted_folder(root: PathLike, shift: DomainShift, count: int, *, seed: int,
                         height: int = 256, width: int = 320,
                         max_disparity: float = 64.0) -> List[Path]:
    """Write ``count`` (>= 1) pairs to ``root/{left,right,disparity}/``; return the left paths."""
    if count < 1:
        msg = f'count must be >= 1, got {count}'
        raise ValueError(msg)
    root = Path(root)
    for sub in ('left', 'right', 'disparity'):
        (root / sub).mkdir(parents=True, exist_ok=True)
    written = []
    for index in range(count):
        sample = render_shifted(shift, seed, index, height=height, width=width,
                                max_disparity=max_disparity)
        name = f'{index:04d}'
        cv2.imwrite(str(root / 'left' / f'{name}.png'), sample.left[..., ::-1])
        cv2.imwrite(str(root / 'right' / f'{name}.png'), sample.right[..., ::-1])
        write_pfm(root / 'disparity' / f'{name}.pfm', sample.disparity)
        written.append(root / 'left' / f'{name}.png')
    return written
