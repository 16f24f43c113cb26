"""
The synthetic domains the uncertainty calibration is fitted on and checked against.

Real cameras differ from the training scenes in ways nobody can enumerate, so the
map is fitted on three synthetic domains at once and its conservatism was chosen
by leaving one domain out (see docs/uncertainty.md):

- ``standard``: the training generator's settings;
- ``photometric``: stronger blur, noise and left/right gain/gamma differences, more
  textureless and repetitive surfaces;
- ``camera``: a larger image (384x512) with the small disparities of a real rig
  (at most 96 px, mostly below 64).

Each domain has a calibration seed and a held-out seed, all distinct from the
training seeds (0-7) and the validation seed's other uses. The standard domain's
held-out set is the synthetic validation set (seed 12345).
"""

from __future__ import annotations

import dataclasses
import enum
from typing import Dict, Iterator

from ..data.pair import StereoPair
from ..data.sources import synthetic_pairs, SYNTHETIC_VALIDATION_SEED
from ..data.synthetic import SyntheticConfig


class SyntheticDomain(str, enum.Enum):
    """A family of synthetic scenes (see the module docstring)."""

    STANDARD = 'standard'
    PHOTOMETRIC = 'photometric'
    CAMERA = 'camera'


#: Seeds of the pairs the map is fitted on.
CALIBRATION_SEEDS: Dict[SyntheticDomain, int] = {
    SyntheticDomain.STANDARD: 2400, SyntheticDomain.PHOTOMETRIC: 2401,
    SyntheticDomain.CAMERA: 2404}
#: Seeds of the held-out pairs of each domain (never fitted on).
HELD_OUT_SEEDS: Dict[SyntheticDomain, int] = {
    SyntheticDomain.STANDARD: SYNTHETIC_VALIDATION_SEED, SyntheticDomain.PHOTOMETRIC: 2402,
    SyntheticDomain.CAMERA: 2405}
#: Calibration pairs per domain (the camera domain's are 2.4x larger).
CALIBRATION_PAIRS: Dict[SyntheticDomain, int] = {
    SyntheticDomain.STANDARD: 48, SyntheticDomain.PHOTOMETRIC: 48,
    SyntheticDomain.CAMERA: 32}


def domain_config(domain: SyntheticDomain,
                  base: SyntheticConfig = SyntheticConfig()) -> SyntheticConfig:
    """
    Return the generator settings of ``domain``.

    :param domain: the domain.
    :param base: settings the standard and photometric domains start from (their
        image size included); the camera domain fixes its own size and disparities.
    """
    domain = SyntheticDomain(domain)
    if domain is SyntheticDomain.PHOTOMETRIC:
        return dataclasses.replace(base, blur_prob=0.8, max_blur_sigma=2.0,
                                   max_noise_std=10.0, asymmetry=2.5, textureless_prob=0.2,
                                   repetitive_prob=0.15, photo_texture_prob=0.5)
    if domain is SyntheticDomain.CAMERA:
        return dataclasses.replace(base, height=384, width=512, max_disparity=96.0,
                                   typical_max_disparity=64.0, large_disparity_prob=0.1)
    return base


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
    for pair in synthetic_pairs(count, config=domain_config(domain, base), seed=seeds[domain]):
        yield dataclasses.replace(pair, name=f'{domain.value}_{pair.name}')
