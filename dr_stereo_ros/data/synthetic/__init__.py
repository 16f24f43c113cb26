"""Procedural stereo pairs with exact dense ground truth, deterministic in the seed."""

from .config import SyntheticConfig
from .dataset import DomainMixture, SyntheticStereo
from .domains import domain_config, SyntheticDomain
from .render import render_pair, SyntheticSample
from .texture import PHOTO_TEXTURES

__all__ = ['domain_config', 'DomainMixture', 'PHOTO_TEXTURES', 'render_pair', 'SyntheticConfig',
           'SyntheticDomain', 'SyntheticSample', 'SyntheticStereo']
