"""
DDS transport settings in force and the bundled Fast DDS profile (ROS-free).

Call :func:`apply_bundled_profile` before the ROS context exists (docs/transport.md).
"""

from .fastdds import (apply_bundled_profile, bundled_profile, bundled_profile_variables,
                      DOCS_SECTION, FASTDDS_RMWS, SEGMENT_BYTES, transport_in_force,
                      TransportSettings, TransportSource)

__all__ = ['DOCS_SECTION', 'FASTDDS_RMWS', 'SEGMENT_BYTES', 'TransportSettings',
           'TransportSource', 'apply_bundled_profile', 'bundled_profile',
           'bundled_profile_variables', 'transport_in_force']
