"""Build the network a :class:`~.config.DRStereoConfig` describes."""

from __future__ import annotations

from typing import Union

from .config import Architecture, DRStereoConfig
from .dr_stereo import DRStereo
from .fast_stereo import FastDRStereo

#: Either network; both return a :class:`~.dr_stereo.DRStereoOutput`.
StereoNetwork = Union[DRStereo, FastDRStereo]


def build_network(config: DRStereoConfig) -> StereoNetwork:
    """Return a new network with random weights for ``config``'s architecture."""
    if config.architecture is Architecture.FAST:
        return FastDRStereo(config)
    return DRStereo(config)
