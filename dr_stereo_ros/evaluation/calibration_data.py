"""Seeds, pair counts and cameras of the calibration's synthetic domains (docs/uncertainty.md)."""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import Dict, Iterator, Tuple

import cv2
import numpy as np

from ..data.pair import StereoPair
from ..data.sources import synthetic_pairs, SYNTHETIC_VALIDATION_SEED
from ..data.synthetic import render_pair, SyntheticConfig, SyntheticSample
from ..data.synthetic.domain_shift import apply_camera, DomainShift, TextureFamily
from ..data.synthetic.domains import domain_config, SyntheticDomain


#: Seeds of the pairs the map is fitted on.
CALIBRATION_SEEDS: Dict[SyntheticDomain, int] = {
    SyntheticDomain.STANDARD: 2400, SyntheticDomain.PHOTOMETRIC: 2401,
    SyntheticDomain.CAMERA: 2404, SyntheticDomain.SHIFTED: 2406,
    SyntheticDomain.SMALL: 2412}
#: Seeds of the held-out pairs of each domain (never fitted on).
HELD_OUT_SEEDS: Dict[SyntheticDomain, int] = {
    SyntheticDomain.STANDARD: SYNTHETIC_VALIDATION_SEED, SyntheticDomain.PHOTOMETRIC: 2402,
    SyntheticDomain.CAMERA: 2405, SyntheticDomain.SHIFTED: 2410,
    SyntheticDomain.SMALL: 2413}
#: Calibration pairs per domain (the camera domain's are 2.4x larger).
CALIBRATION_PAIRS: Dict[SyntheticDomain, int] = {
    SyntheticDomain.STANDARD: 48, SyntheticDomain.PHOTOMETRIC: 48,
    SyntheticDomain.CAMERA: 32, SyntheticDomain.SHIFTED: 48,
    SyntheticDomain.SMALL: 32}
#: The domains the map is fitted on by default. The shifted domain is left out, so
#: that the proxy is a family of cameras the fit never saw (docs/uncertainty.md).
FIT_DOMAINS: Tuple[SyntheticDomain, ...] = (
    SyntheticDomain.STANDARD, SyntheticDomain.PHOTOMETRIC, SyntheticDomain.CAMERA)
#: The real-scene proxy: this domain's held-out pairs (scored, never fitted on).
PROXY_DOMAIN = SyntheticDomain.SHIFTED
PROXY_PAIRS = 40
#: Severity range of the shifted domain: calibration pairs, held-out (proxy) pairs.
SHIFT_SEVERITY: Dict[bool, Tuple[float, float]] = {False: (0.0, 0.7), True: (0.3, 1.0)}
#: Texture families of the shifted domain: calibration pairs, held-out (proxy) pairs.
SHIFT_TEXTURES: Dict[bool, Tuple[TextureFamily, ...]] = {
    False: (TextureFamily.DEFAULT, TextureFamily.NOISE, TextureFamily.REPETITIVE),
    True: tuple(TextureFamily)}


def domain_pairs(domain: SyntheticDomain, count: int, *, held_out: bool,
                 base: SyntheticConfig = SyntheticConfig()) -> Iterator[StereoPair]:
    """Yield ``count`` held-out (``held_out``) or calibration pairs of ``domain``."""
    domain = SyntheticDomain(domain)
    seeds = HELD_OUT_SEEDS if held_out else CALIBRATION_SEEDS
    if domain is SyntheticDomain.SHIFTED:
        yield from _shifted_pairs(count, seeds[domain], held_out, domain_config(domain, base))
        return
    for pair in synthetic_pairs(count, config=domain_config(domain, base), seed=seeds[domain]):
        yield dataclasses.replace(pair, name=f'{domain.value}_{pair.name}')


@dataclass(frozen=True)
class CameraPairShift:
    """
    One drawn shift of the ``shifted`` domain.

    :ivar cameras: gain, gamma, noise, textures (``blur_sigma``: the left camera's).
    :ivar right_blur_sigma: the right camera's blur.
    :ivar vertical_offset_px: the right view's downward shift (px; disparity unchanged).
    """

    cameras: DomainShift
    right_blur_sigma: float
    vertical_offset_px: float

    def apply(self, sample: SyntheticSample, seed: int) -> SyntheticSample:
        """Return ``sample`` seen through these cameras (ground truth untouched)."""
        shift = self.cameras
        rng = np.random.default_rng([int(seed), 0x5E1F7])
        left = apply_camera(sample.left_clean, shift.left_gain, shift.left_gamma,
                            shift.blur_sigma, shift.noise_sigma, rng)
        right = sample.right_clean
        if self.vertical_offset_px:
            move = np.float32([[1, 0, 0], [0, 1, self.vertical_offset_px]])
            right = cv2.warpAffine(right, move, (right.shape[1], right.shape[0]),
                                   flags=cv2.INTER_LINEAR, borderMode=cv2.BORDER_REFLECT)
        right = apply_camera(right, shift.right_gain, shift.right_gamma,
                             self.right_blur_sigma, shift.noise_sigma, rng)
        return dataclasses.replace(sample, left=left, right=right)


def random_shift(rng: np.random.Generator, severity: float,
                 textures: Tuple[TextureFamily, ...]) -> CameraPairShift:
    """Draw one pair of shifted cameras of ``severity`` (0 = none, 1 = harsh)."""
    def camera() -> Tuple[Tuple[float, float, float], float, float]:
        gain = 1.0 + severity * rng.uniform(-0.2, 0.2, 3)
        return (tuple(float(g) for g in gain),
                float(np.exp(severity * rng.uniform(-0.35, 0.35))),
                float(2.0 * severity * rng.uniform(0.3, 1.0)))

    left_gain, left_gamma, left_blur = camera()
    right_gain, right_gamma, right_blur = camera()
    cameras = DomainShift(blur_sigma=left_blur,
                          noise_sigma=float(8.0 * severity * rng.uniform(0.3, 1.0)),
                          left_gain=left_gain, right_gain=right_gain, left_gamma=left_gamma,
                          right_gamma=right_gamma,
                          textures=textures[int(rng.integers(len(textures)))])
    return CameraPairShift(cameras, right_blur, float(severity * rng.uniform(-1.0, 1.0)))


def _shifted_pairs(count: int, seed: int, held_out: bool,
                   config: SyntheticConfig) -> Iterator[StereoPair]:
    """Yield the shifted domain's pairs: a new :func:`random_shift` for each one."""
    low, high = SHIFT_SEVERITY[held_out]
    for index in range(count):
        rng = np.random.default_rng([seed, index])
        shift = random_shift(rng, float(rng.uniform(low, high)), SHIFT_TEXTURES[held_out])
        photo, flat, periodic = shift.cameras.textures.probabilities()
        scene = dataclasses.replace(config, photo_texture_prob=photo, textureless_prob=flat,
                                    repetitive_prob=periodic)
        sample = shift.apply(render_pair(rng, scene), seed=seed * 100_003 + index)
        yield StereoPair(f'shifted_synthetic_{index:04d}', sample.left, sample.right,
                         sample.disparity, np.isfinite(sample.disparity),
                         metadata={'dataset': 'synthetic', 'seed': seed,
                                   'index': index, 'shift': repr(shift)})
