"""The DR-Stereo network: configuration, modules and checkpoint I/O."""

from .config import Architecture, DRStereoConfig
from .dr_stereo import DRStereo, DRStereoOutput
from .fast_stereo import FastDRStereo
from .network import build_network, StereoNetwork

__all__ = ['Architecture', 'build_network', 'DRStereo', 'DRStereoConfig', 'DRStereoOutput',
           'FastDRStereo', 'StereoNetwork']
