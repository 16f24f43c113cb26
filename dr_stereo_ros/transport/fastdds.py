"""The Fast DDS transport settings in force, from the environment, and the bundled profile."""

from __future__ import annotations

from dataclasses import dataclass
import enum
import os
from pathlib import Path
from typing import Dict, Mapping, MutableMapping, Optional, Union

#: The profile file shipped with the package.
PROFILE_NAME = 'fastdds_large_messages.xml'
#: Shared-memory segment of the bundled profile (bytes).
SEGMENT_BYTES = 128 * 1024 * 1024
#: The rmw implementations that run on Fast DDS (Jazzy's default is the first).
FASTDDS_RMWS = ('rmw_fastrtps_cpp', 'rmw_fastrtps_dynamic_cpp')
#: Read by Fast DDS 2.x (ROS 2 Jazzy, including the PyPI wheels' 2.14).
PROFILE_VARIABLE = 'FASTRTPS_DEFAULT_PROFILES_FILE'
#: Read by Fast DDS 3.x (later ROS 2 releases); Fast DDS 2.x ignores it.
PROFILE_VARIABLE_3 = 'FASTDDS_DEFAULT_PROFILES_FILE'
BUILTIN_TRANSPORTS_VARIABLE = 'FASTDDS_BUILTIN_TRANSPORTS'
#: Fast DDS loads this file from the working directory unless SKIP_DEFAULT_XML_FILE=1.
WORKING_DIRECTORY_PROFILE = 'DEFAULT_FASTRTPS_PROFILES.xml'
#: Where the symptom and the fix are documented.
DOCS_SECTION = 'docs/transport.md#configuring-the-sender'


class TransportSource(enum.Enum):
    """Who chose the transport settings in force."""

    #: The bundled profile (set by :func:`apply_bundled_profile` or by the user).
    BUNDLED_PROFILE = 'bundled profile'
    #: A Fast DDS profile file of the user's.
    USER_PROFILE = 'user profile'
    #: ``FASTDDS_BUILTIN_TRANSPORTS``, set by the user.
    USER_BUILTIN_TRANSPORTS = 'user builtin transports'
    #: An rmw other than Fast DDS: its own configuration applies.
    OTHER_RMW = 'other rmw'
    #: Nothing set: Fast DDS's defaults (512 KiB shared memory).
    FASTDDS_DEFAULTS = 'Fast DDS defaults'


@dataclass(frozen=True)
class TransportSettings:
    """
    The transport settings a process runs with: ``source``, ``rmw``, ``note`` ('' if none).

    ``setting`` is the profile path or ``FASTDDS_BUILTIN_TRANSPORTS`` value; ``variable``
    the environment variable naming it, or None.
    """

    source: TransportSource
    rmw: str
    variable: Optional[str] = None
    setting: Optional[str] = None
    note: str = ''

    @property
    def large_messages_ok(self) -> bool:
        """Return True when full-size images are known to be sent intact."""
        return self.source is TransportSource.BUNDLED_PROFILE

    def describe(self) -> str:
        """Return a one-line description for a startup log line."""
        if self.source is TransportSource.BUNDLED_PROFILE:
            text = (f'bundled Fast DDS profile ({SEGMENT_BYTES >> 20} MB shared memory + '
                    f'UDPv4), {self.variable}={self.setting}')
        elif self.source is TransportSource.USER_PROFILE:
            where = f'{self.variable}={self.setting}' if self.variable else self.setting
            text = f'your Fast DDS profile {where}'
        elif self.source is TransportSource.USER_BUILTIN_TRANSPORTS:
            text = f'your {self.variable}={self.setting}'
        elif self.source is TransportSource.OTHER_RMW:
            text = f'{self.rmw}, with its own transport configuration'
        else:
            text = (f'Fast DDS defaults (512 KiB shared memory: full-size images can be '
                    f'lost, see {DOCS_SECTION})')
        return f'{text}; {self.note}' if self.note else text


def bundled_profile() -> Path:
    """Return the path of the bundled Fast DDS profile (inside the package)."""
    return Path(__file__).resolve().parent / PROFILE_NAME


def _is_bundled(path: str) -> bool:
    """Return True for the bundled file or a copy of it (e.g. the installed share/ one)."""
    try:
        candidate = Path(path).resolve()
        return candidate == bundled_profile() or (
            candidate.name == PROFILE_NAME
            and candidate.read_bytes() == bundled_profile().read_bytes())
    except (OSError, RuntimeError):
        return False


def transport_in_force(environ: Mapping[str, str],
                       cwd: Union[str, Path, None] = None) -> TransportSettings:
    """Return the settings a participant of ``environ`` in ``cwd`` (default: cwd) would use."""
    rmw = environ.get('RMW_IMPLEMENTATION') or FASTDDS_RMWS[0]
    if rmw not in FASTDDS_RMWS:
        return TransportSettings(TransportSource.OTHER_RMW, rmw)
    profile = environ.get(PROFILE_VARIABLE)
    if profile:
        if _is_bundled(profile):
            return TransportSettings(TransportSource.BUNDLED_PROFILE, rmw, PROFILE_VARIABLE,
                                     profile)
        missing = '' if Path(profile).is_file() else (
            'the file does not exist, so Fast DDS runs with its defaults')
        return TransportSettings(TransportSource.USER_PROFILE, rmw, PROFILE_VARIABLE, profile,
                                 missing)
    profile = environ.get(PROFILE_VARIABLE_3)
    if profile and not _is_bundled(profile):
        return TransportSettings(
            TransportSource.USER_PROFILE, rmw, PROFILE_VARIABLE_3, profile,
            note=f"Fast DDS 3 reads {PROFILE_VARIABLE_3}; Jazzy's Fast DDS 2 reads only "
                 f'{PROFILE_VARIABLE}')
    builtin = environ.get(BUILTIN_TRANSPORTS_VARIABLE)
    if builtin:
        note = ''
        if environ.get('ROS_AUTOMATIC_DISCOVERY_RANGE', '').upper() == 'LOCALHOST':
            note = ('rmw_fastrtps does not apply it with ROS_AUTOMATIC_DISCOVERY_RANGE='
                    f'LOCALHOST; a profile file does (see {DOCS_SECTION})')
        return TransportSettings(TransportSource.USER_BUILTIN_TRANSPORTS, rmw,
                                 BUILTIN_TRANSPORTS_VARIABLE, builtin, note)
    local = Path(os.getcwd() if cwd is None else cwd) / WORKING_DIRECTORY_PROFILE
    if environ.get('SKIP_DEFAULT_XML_FILE') != '1' and local.is_file():
        return TransportSettings(TransportSource.USER_PROFILE, rmw, None, str(local),
                                 note='Fast DDS loads it from the working directory')
    return TransportSettings(TransportSource.FASTDDS_DEFAULTS, rmw)


def bundled_profile_variables(settings: TransportSettings) -> Dict[str, str]:
    """Return the variables selecting the bundled profile (none unless defaults)."""
    if settings.source is not TransportSource.FASTDDS_DEFAULTS:
        return {}
    path = str(bundled_profile())
    return {PROFILE_VARIABLE: path, PROFILE_VARIABLE_3: path}


def apply_bundled_profile(environ: Optional[MutableMapping[str, str]] = None,
                          cwd: Union[str, Path, None] = None) -> TransportSettings:
    """
    Select the bundled profile in ``environ`` (default ``os.environ``) unless the user chose.

    Call before ``rclpy.init``; return what is in force.
    """
    environ = os.environ if environ is None else environ
    environ.update(bundled_profile_variables(transport_in_force(environ, cwd)))
    return transport_in_force(environ, cwd)
