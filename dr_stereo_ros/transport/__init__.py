"""
Which DDS transport settings a process sends with, and the bundled Fast DDS profile.

ROS-free: the node, ``dr-stereo-replay --live`` and the launch file call
:func:`apply_bundled_profile` (or read :func:`transport_in_force`) before the
ROS context exists. ``python3 -m dr_stereo_ros.transport`` prints the profile's
path, for a camera driver's environment (docs/transport.md).
"""

from .fastdds import (apply_bundled_profile, bundled_profile, bundled_profile_variables,
                      DOCS_SECTION, FASTDDS_RMWS, SEGMENT_BYTES, transport_in_force,
                      TransportSettings, TransportSource)

__all__ = ['DOCS_SECTION', 'FASTDDS_RMWS', 'SEGMENT_BYTES', 'TransportSettings',
           'TransportSource', 'apply_bundled_profile', 'bundled_profile',
           'bundled_profile_variables', 'transport_in_force']
