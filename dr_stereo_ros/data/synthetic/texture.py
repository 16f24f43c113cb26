"""Textures of the scene layers: scikit-image photographs, noise, stripes, flat surfaces."""

from __future__ import annotations

from dataclasses import dataclass
import functools
import math
from typing import Tuple

import cv2
import numpy as np

from .config import SyntheticConfig


# Photographs of scikit-image's data module used as textures. The held-out
# stereo_motorcycle pair is deliberately absent.
PHOTO_TEXTURES = (
    'astronaut', 'brick', 'camera', 'cell', 'chelsea', 'clock', 'coffee', 'coins',
    'colorwheel', 'grass', 'gravel', 'hubble_deep_field', 'immunohistochemistry',
    'moon', 'page', 'retina', 'rocket', 'text',
)

_NOISE_BANK_SIZE = 16
_NOISE_BANK_SEED = 20240917
_TEXTURE_SIDE = 512


@dataclass(frozen=True)
class Texture:
    """Texture image, the image->texture affine map and a pointwise colour map."""

    image: np.ndarray
    matrix: np.ndarray
    border: int
    scale: np.ndarray
    level: np.ndarray


@functools.lru_cache(maxsize=1)
def _photo_bank() -> Tuple[Tuple[np.ndarray, np.ndarray], ...]:
    """Load the scikit-image photographs once per process (full and half size)."""
    from skimage import data as skdata  # imported lazily: only the generator needs it

    bank = []
    for name in PHOTO_TEXTURES:
        image = np.asarray(getattr(skdata, name)())
        if image.ndim == 2:
            image = np.repeat(image[..., None], 3, axis=2)
        image = np.ascontiguousarray(image[..., :3])
        if image.dtype != np.uint8:
            image = (255 * (image > 0)).astype(np.uint8) if image.dtype == bool else \
                np.clip(image, 0, 255).astype(np.uint8)
        side = max(image.shape[:2])
        if side > _TEXTURE_SIDE:
            factor = _TEXTURE_SIDE / side
            size = (round(image.shape[1] * factor), round(image.shape[0] * factor))
            image = cv2.resize(image, size, interpolation=cv2.INTER_AREA)
        bank.append((image, cv2.pyrDown(image)))
    return tuple(bank)


@functools.lru_cache(maxsize=1)
def _noise_bank() -> Tuple[np.ndarray, ...]:
    """Multi-scale (1/f-like) noise textures, generated once with a fixed seed."""
    rng = np.random.default_rng(_NOISE_BANK_SEED)
    side = 256
    bank = []
    for i in range(_NOISE_BANK_SIZE):
        beta = rng.uniform(0.4, 1.3)
        channels = 3 if i % 2 else 1
        total = np.zeros((side, side, channels), np.float32)
        for octave in range(7):
            cells = 2 ** (octave + 1)
            grid = rng.standard_normal((cells, cells, channels)).astype(np.float32)
            up = cv2.resize(grid, (side, side), interpolation=cv2.INTER_CUBIC)
            total += up.reshape(side, side, channels) * 2.0 ** (-octave * beta)
        total -= total.min()
        total *= 255.0 / max(float(total.max()), 1e-6)
        if channels == 1:
            total = np.repeat(total, 3, axis=2)
        bank.append(total.astype(np.uint8))
    return tuple(bank)


def random_texture(rng: np.random.Generator, cfg: SyntheticConfig, size: Tuple[int, int],
                   *, background: bool) -> Texture:
    """Draw a layer's texture: photograph, flat, periodic or noise, and its placement."""
    u = rng.random()
    contrast = rng.uniform(0.5, 1.3)
    if u < cfg.photo_texture_prob:
        full, half = _photo_bank()[int(rng.integers(len(PHOTO_TEXTURES)))]
        scale = math.exp(rng.uniform(math.log(0.4), math.log(2.5)))
        image = full
        if scale > 1.4:  # pre-filtered level instead of aliased minification
            image, scale = half, scale / 2
        border = cv2.BORDER_REFLECT101
    elif u < cfg.photo_texture_prob + cfg.textureless_prob:
        image = rng.integers(0, 256, (2, 2, 3), dtype=np.uint8)
        scale = 1.0 / max(size[0], size[1], 1) * rng.uniform(0.2, 1.5)
        contrast = rng.uniform(0.0, 0.5)
        border = cv2.BORDER_REPLICATE
    elif u < cfg.photo_texture_prob + cfg.textureless_prob + cfg.repetitive_prob:
        image = _periodic_tile(rng)
        scale = rng.uniform(0.7, 1.3)
        border = cv2.BORDER_WRAP
    else:
        bank = _noise_bank()
        image = bank[int(rng.integers(len(bank)))]
        scale = math.exp(rng.uniform(math.log(0.5), math.log(1.5)))
        border = cv2.BORDER_REFLECT101
    if rng.random() < (0.05 if background else 0.12):
        contrast *= rng.uniform(0.03, 0.2)  # nearly textureless surface
    theta = rng.uniform(-np.pi, np.pi) if rng.random() < 0.5 else rng.normal(0, 0.2)
    aspect = math.exp(rng.normal(0, 0.15))
    ct, st = math.cos(theta) * scale, math.sin(theta) * scale
    tex_h, tex_w = image.shape[:2]
    matrix = np.array([[ct * aspect, -st * aspect, rng.uniform(0, tex_w)],
                       [st / aspect, ct / aspect, rng.uniform(0, tex_h)],
                       [0.0, 0.0, 1.0]])
    gain = rng.uniform(0.6, 1.4, 3) if rng.random() < 0.7 else np.full(3, rng.uniform(0.7, 1.3))
    level = rng.uniform(50, 205, 3) if rng.random() < 0.6 else np.full(3, rng.uniform(40, 215))
    return Texture(image, matrix, border, (contrast * gain).astype(np.float32),
                   level.astype(np.float32))


def _periodic_tile(rng: np.random.Generator) -> np.ndarray:
    """One period of stripes or a checkerboard (tiled by BORDER_WRAP)."""
    period = int(rng.integers(3, 25))
    colours = rng.integers(0, 256, (2, 3)).astype(np.float32)
    coords = (np.arange(2 * period) + 0.5) / period
    if rng.random() < 0.5:
        profile = 0.5 + 0.5 * np.sin(np.pi * coords)  # smooth stripes
        weights = np.broadcast_to(profile[None, :], (2 * period, 2 * period))
    else:
        cells = np.floor(coords).astype(int) % 2
        if rng.random() < 0.5:
            weights = np.broadcast_to(cells[None, :], (2 * period, 2 * period))
        else:
            weights = cells[None, :] ^ cells[:, None]
    weights = np.asarray(weights, np.float32)[..., None]
    tile = colours[0] * (1 - weights) + colours[1] * weights
    return tile.astype(np.uint8)
