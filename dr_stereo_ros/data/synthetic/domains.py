"""
Named families of generator settings: the synthetic domains.

Real cameras differ from the training scenes in ways nobody can enumerate, so the
project scores (and fits its uncertainty calibration) on several families of
synthetic scenes, and a training run may mix some of them:

- ``standard``: the generator's defaults, the training scenes;
- ``photometric``: stronger blur, noise and left/right gain/gamma differences, more
  textureless and repetitive surfaces;
- ``camera``: the small disparities of a real rig (at most 96 px, mostly below 64);
  scored at a larger image (384x512);
- ``small``: small disparities (at most 30 px, as at a long range-to-baseline
  ratio: outdoor and driving scenes) on more strongly slanted surfaces, where
  only sub-pixel precision separates good from bad;
- ``shifted``: scenes seen through two cameras unlike the training ones (per-camera
  gain, gamma and blur, sensor noise, other texture families, a sub-pixel vertical
  misalignment). Only its disparity range is a generator setting; the cameras are
  applied to rendered pairs by ``dr_stereo_ros.evaluation.calibration_data``. It is
  the held-out proxy for real scenes, so training never uses it.
"""

from __future__ import annotations

import dataclasses
import enum
from typing import Iterable, Tuple, Union

from .config import SyntheticConfig


class SyntheticDomain(str, enum.Enum):
    """A family of synthetic scenes (see the module docstring)."""

    STANDARD = 'standard'
    PHOTOMETRIC = 'photometric'
    CAMERA = 'camera'
    SMALL = 'small'
    SHIFTED = 'shifted'


#: Largest disparity of the shifted domain's scenes (a real rig's range).
SHIFTED_MAX_DISPARITY = 64.0
#: Largest disparity of the small-disparity domain's scenes.
SMALL_MAX_DISPARITY = 30.0
#: Image size (height, width) the camera domain is scored at.
CAMERA_IMAGE_SIZE = (384, 512)


def domain_config(domain: SyntheticDomain, base: SyntheticConfig = SyntheticConfig(), *,
                  keep_size: bool = False) -> SyntheticConfig:
    """
    Return the generator settings of ``domain``.

    :param domain: the domain (or its name).
    :param base: settings every domain starts from, its image size included.
    :param keep_size: keep ``base``'s image size for the camera domain too (training
        crops); otherwise that domain is rendered at :data:`CAMERA_IMAGE_SIZE`.
    :raises ValueError: for an unknown domain name.
    """
    domain = SyntheticDomain(domain)
    if domain is SyntheticDomain.SHIFTED:
        return dataclasses.replace(base, max_disparity=SHIFTED_MAX_DISPARITY,
                                   typical_max_disparity=0.75 * SHIFTED_MAX_DISPARITY,
                                   large_disparity_prob=0.0, augment=False)
    if domain is SyntheticDomain.PHOTOMETRIC:
        return dataclasses.replace(base, blur_prob=0.8, max_blur_sigma=2.0,
                                   max_noise_std=10.0, asymmetry=2.5, textureless_prob=0.2,
                                   repetitive_prob=0.15, photo_texture_prob=0.5)
    if domain is SyntheticDomain.CAMERA:
        height, width = (base.height, base.width) if keep_size else CAMERA_IMAGE_SIZE
        return dataclasses.replace(base, height=height, width=width, max_disparity=96.0,
                                   typical_max_disparity=64.0, large_disparity_prob=0.1)
    if domain is SyntheticDomain.SMALL:
        return dataclasses.replace(base, max_disparity=SMALL_MAX_DISPARITY,
                                   typical_max_disparity=SMALL_MAX_DISPARITY,
                                   large_disparity_prob=0.0, max_slope=0.3)
    return base


#: The domains a training run may draw pairs from (all but the held-out proxy).
TRAINABLE_DOMAINS = tuple(d for d in SyntheticDomain if d is not SyntheticDomain.SHIFTED)


def trainable_domains(value: Union[str, Iterable[Union[str, SyntheticDomain]]]
                      ) -> Tuple[SyntheticDomain, ...]:
    """
    Read the domains a training run draws from: domains or names, or a comma list.

    :param value: e.g. ``'standard,camera'`` or ``[SyntheticDomain.STANDARD]``.
    :raises ValueError: for an unknown name, no domain, a domain named twice, or the
        shifted domain (the held-out proxy for real scenes).
    """
    names = value.split(',') if isinstance(value, str) else list(value)
    try:
        domains = tuple(SyntheticDomain(getattr(n, 'value', n).strip()) for n in names)
    except ValueError:
        known = ', '.join(d.value for d in TRAINABLE_DOMAINS)
        msg = f'training domains must be among {known}, got {value!r}'
        raise ValueError(msg) from None
    if not domains or len(set(domains)) != len(domains):
        msg = f'training needs at least one domain, each once, got {value!r}'
        raise ValueError(msg)
    if SyntheticDomain.SHIFTED in domains:
        msg = ("the 'shifted' domain is the held-out proxy for real scenes and is never "
               'trained on; choose among ' + ', '.join(d.value for d in TRAINABLE_DOMAINS))
        raise ValueError(msg)
    return domains
