"""
The synthetic domains the uncertainty calibration is fitted on and checked against.

Real cameras differ from the training scenes in ways nobody can enumerate, so the
map is fitted on several synthetic domains at once (:data:`FIT_DOMAINS`), its
conservatism chosen by leaving one domain out, and it is scored on a proxy for
real scenes (see docs/uncertainty.md). The domains' generator settings are
:mod:`dr_stereo_ros.data.synthetic.domains`; this module adds their seeds and pair
counts and the shifted domain's cameras:

- ``standard``: the training generator's settings;
- ``photometric``: stronger blur, noise and left/right gain/gamma differences, more
  textureless and repetitive surfaces;
- ``camera``: a larger image (384x512) with the small disparities of a real rig
  (at most 96 px, mostly below 64);
- ``shifted``: scenes seen through two cameras unlike the training ones
  (:mod:`~dr_stereo_ros.data.synthetic.domain_shift`: per-camera gain, gamma and blur,
  sensor noise, other texture families, plus a sub-pixel vertical misalignment),
  a new shift drawn for every pair. Its
  held-out pairs are the *real-scene proxy* the method was chosen on: they are
  drawn harsher than its calibration pairs (severity up to 1 instead of 0.7) and
  include a texture family the calibration pairs never show (weak texture).

Each domain has a calibration seed and a held-out seed, all distinct from the
training seeds (0-7) and the validation seed's other uses. The standard domain's
held-out set is the synthetic validation set (seed 12345).
"""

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
    """
    Yield ``count`` pairs of ``domain``: its calibration pairs or its held-out ones.

    :param domain: the domain.
    :param count: number of pairs.
    :param held_out: True for the held-out seed, False for the calibration seed.
    :param base: see :func:`domain_config`.
    """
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
    One drawn shift of the ``shifted`` domain: a :class:`DomainShift` and what it lacks.

    :ivar cameras: gain, gamma, noise, texture family (its ``blur_sigma`` is the
        left camera's).
    :ivar right_blur_sigma: the right camera's blur (the two lenses focus differently).
    :ivar vertical_offset_px: residual rectification error: the right view is moved
        down by this many pixels (sub-pixel, bilinear); the disparity is unchanged.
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
    """
    Draw one pair of shifted cameras of the given ``severity`` (0 = none, 1 = harsh).

    At severity 1: each camera's blur up to 2 px, noise up to 8 gray levels, each
    camera's gains within +-20 % per channel and its gamma within exp(+-0.35), and
    a vertical misalignment of up to 1 px either way.
    """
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
