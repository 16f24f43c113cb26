"""Photometric augmentation of a rendered pair, different per view; never moves pixels."""

from __future__ import annotations

import math
from typing import Tuple

import cv2
import numpy as np

from .config import SyntheticConfig


def quantize(image: np.ndarray) -> np.ndarray:
    """Round and clip to uint8."""
    return np.clip(np.rint(image), 0, 255).astype(np.uint8)


def augment_pair(rng: np.random.Generator, cfg: SyntheticConfig, left: np.ndarray,
                 right: np.ndarray) -> Tuple[np.ndarray, np.ndarray]:
    """Asymmetric photometric changes, blur and noise; geometry is untouched."""
    gray = rng.random() < cfg.grayscale_prob
    if gray:
        left = cv2.cvtColor(cv2.cvtColor(left, cv2.COLOR_RGB2GRAY), cv2.COLOR_GRAY2RGB)
        right = cv2.cvtColor(cv2.cvtColor(right, cv2.COLOR_RGB2GRAY), cv2.COLOR_GRAY2RGB)
    base_gamma = math.exp(rng.uniform(-0.3, 0.3))
    base_contrast = rng.uniform(0.75, 1.25)
    base_brightness = rng.uniform(-25, 25)
    base_gain = rng.uniform(0.85, 1.15, 3)
    blur = rng.random() < cfg.blur_prob
    a = cfg.asymmetry
    out = []
    for image in (left, right):
        gamma = base_gamma * math.exp(a * rng.uniform(-0.1, 0.1))
        contrast = base_contrast * (1 + a * rng.uniform(-0.1, 0.1))
        brightness = base_brightness + a * rng.uniform(-10, 10)
        gain = base_gain * (1 + a * rng.uniform(-0.05, 0.05, 3))
        if gray:
            gain = np.full(3, gain.mean())
        levels = 255.0 * (np.arange(256) / 255.0) ** gamma
        levels = (levels - 128.0) * contrast + 128.0 + brightness
        lut = np.clip(np.rint(levels[:, None] * gain[None, :]), 0, 255).astype(np.uint8)
        image = cv2.LUT(image, lut.reshape(256, 1, 3))
        if blur and cfg.max_blur_sigma > 0:
            sigma = rng.uniform(0.2, 1.0) * cfg.max_blur_sigma
            image = cv2.GaussianBlur(image, (0, 0), sigma)
        std = rng.uniform(0, cfg.max_noise_std)
        if std > 0:
            noise = rng.standard_normal(image.shape, dtype=np.float32) * std
            image = quantize(image.astype(np.float32) + noise)
        out.append(image)
    return out[0], out[1]
