"""Named families of generator settings, the synthetic domains (docs/uncertainty.md)."""

from __future__ import annotations

import dataclasses
import enum
from typing import Iterable, Tuple, Union

from .config import SyntheticConfig


class SyntheticDomain(str, enum.Enum):
    """A family of synthetic scenes; ``shifted`` is the held-out proxy, never trained on."""

    STANDARD = 'standard'        #: the generator's defaults, the training scenes
    PHOTOMETRIC = 'photometric'  #: more blur, noise, L/R gain/gamma, weak texture
    CAMERA = 'camera'            #: a real rig's disparities (<= 96 px), at 384x512
    SMALL = 'small'              #: <= 30 px disparities on strongly slanted surfaces
    SHIFTED = 'shifted'          #: unlike cameras and textures (evaluation.calibration_data)


#: Largest disparity of the shifted domain's scenes (a real rig's range).
SHIFTED_MAX_DISPARITY = 64.0
#: Largest disparity of the small-disparity domain's scenes.
SMALL_MAX_DISPARITY = 30.0
#: Image size (height, width) the camera domain is scored at.
CAMERA_IMAGE_SIZE = (384, 512)


def domain_config(domain: SyntheticDomain, base: SyntheticConfig = SyntheticConfig(), *,
                  keep_size: bool = False) -> SyntheticConfig:
    """Return ``domain``'s generator settings on ``base`` (``keep_size``: also for ``camera``)."""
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
    """Return the training domains of ``'a,b'`` or a sequence; ValueError if bad or ``shifted``."""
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
