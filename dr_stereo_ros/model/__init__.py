"""The DR-Stereo network: configuration, modules and checkpoint I/O."""

from .config import DRStereoConfig
from .dr_stereo import DRStereo, DRStereoOutput

__all__ = ['DRStereo', 'DRStereoConfig', 'DRStereoOutput']
