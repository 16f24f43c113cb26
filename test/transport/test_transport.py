"""Which transport settings are in force, and the bundled Fast DDS profile (transport)."""

import dataclasses
from pathlib import Path
import subprocess
import sys
import xml.etree.ElementTree as ElementTree

from dr_stereo_ros.transport import (apply_bundled_profile, bundled_profile,
                                     bundled_profile_variables, SEGMENT_BYTES,
                                     transport_in_force, TransportSource)
import pytest

ROOT = Path(__file__).resolve().parents[2]
PROFILE = str(bundled_profile())
BOTH = {'FASTRTPS_DEFAULT_PROFILES_FILE': PROFILE, 'FASTDDS_DEFAULT_PROFILES_FILE': PROFILE}


def test_nothing_set_gets_the_bundled_profile_in_both_variables(tmp_path):
    """An empty environment: both profile variables name the bundled file."""
    environ = {'ROS_DOMAIN_ID': '7'}
    before = transport_in_force(environ, tmp_path)
    assert before.source is TransportSource.FASTDDS_DEFAULTS and not before.large_messages_ok
    assert '512 KiB shared memory' in before.describe()
    settings = apply_bundled_profile(environ, tmp_path)
    assert environ == {'ROS_DOMAIN_ID': '7', **BOTH}
    assert settings.source is TransportSource.BUNDLED_PROFILE and settings.large_messages_ok
    assert settings.rmw == 'rmw_fastrtps_cpp'
    assert settings.describe() == ('bundled Fast DDS profile (128 MB shared memory + UDPv4), '
                                   f'FASTRTPS_DEFAULT_PROFILES_FILE={PROFILE}')
    # A child process inherits it and keeps it; applying again changes nothing.
    assert apply_bundled_profile(environ, tmp_path) == settings
    assert environ == {'ROS_DOMAIN_ID': '7', **BOTH}
    with pytest.raises(dataclasses.FrozenInstanceError):
        settings.note = 'changed'


@pytest.mark.parametrize('user, source, described', [
    ({'FASTRTPS_DEFAULT_PROFILES_FILE': __file__}, TransportSource.USER_PROFILE,
     f'your Fast DDS profile FASTRTPS_DEFAULT_PROFILES_FILE={__file__}'),
    ({'FASTDDS_DEFAULT_PROFILES_FILE': '/etc/mine.xml'}, TransportSource.USER_PROFILE,
     'your Fast DDS profile FASTDDS_DEFAULT_PROFILES_FILE=/etc/mine.xml; Fast DDS 3 reads '
     "FASTDDS_DEFAULT_PROFILES_FILE; Jazzy's Fast DDS 2 reads only "
     'FASTRTPS_DEFAULT_PROFILES_FILE'),
    ({'FASTDDS_BUILTIN_TRANSPORTS': 'LARGE_DATA'}, TransportSource.USER_BUILTIN_TRANSPORTS,
     'your FASTDDS_BUILTIN_TRANSPORTS=LARGE_DATA'),
    ({'FASTDDS_BUILTIN_TRANSPORTS': 'DEFAULT?sockets_size=4MB',
      'ROS_AUTOMATIC_DISCOVERY_RANGE': 'LOCALHOST'}, TransportSource.USER_BUILTIN_TRANSPORTS,
     'your FASTDDS_BUILTIN_TRANSPORTS=DEFAULT?sockets_size=4MB; rmw_fastrtps does not apply '
     'it with ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST; a profile file does (see '
     'docs/transport.md#configuring-the-sender)'),
    ({'RMW_IMPLEMENTATION': 'rmw_cyclonedds_cpp'}, TransportSource.OTHER_RMW,
     'rmw_cyclonedds_cpp, with its own transport configuration'),
    ({'FASTRTPS_DEFAULT_PROFILES_FILE': PROFILE}, TransportSource.BUNDLED_PROFILE,
     'bundled Fast DDS profile (128 MB shared memory + UDPv4), '
     f'FASTRTPS_DEFAULT_PROFILES_FILE={PROFILE}'),
])
def test_what_the_user_set_is_kept_and_described(tmp_path, user, source, described):
    """A profile, builtin transports or another rmw of the user's: nothing is changed."""
    environ = dict(user)
    settings = apply_bundled_profile(environ, tmp_path)
    assert environ == user
    assert settings.source is source and settings.describe() == described
    assert bundled_profile_variables(settings) == {}


def test_fastdds_rmws_take_the_profile_and_a_working_directory_profile_wins(tmp_path):
    """rmw_fastrtps_dynamic_cpp is Fast DDS too; DEFAULT_FASTRTPS_PROFILES.xml is the user's."""
    environ = {'RMW_IMPLEMENTATION': 'rmw_fastrtps_dynamic_cpp'}
    assert apply_bundled_profile(environ, tmp_path).source is TransportSource.BUNDLED_PROFILE
    local = tmp_path / 'DEFAULT_FASTRTPS_PROFILES.xml'
    local.write_text('<profiles/>')
    environ = {}
    settings = apply_bundled_profile(environ, tmp_path)
    assert environ == {} and settings.source is TransportSource.USER_PROFILE
    assert settings.describe() == (f'your Fast DDS profile {local}; Fast DDS loads it from '
                                   'the working directory')
    # SKIP_DEFAULT_XML_FILE=1 makes Fast DDS ignore that file: the bundled one applies.
    environ = {'SKIP_DEFAULT_XML_FILE': '1'}
    assert apply_bundled_profile(environ, tmp_path).source is TransportSource.BUNDLED_PROFILE
    assert environ == {'SKIP_DEFAULT_XML_FILE': '1', **BOTH}


def test_the_profile_is_the_default_participant_with_big_shared_memory_and_udp():
    """128 MB SHM + UDPv4 only, as the default participant profile, and nothing else."""
    root = ElementTree.parse(PROFILE).getroot()
    ns = {'p': root.tag[1:].split('}')[0]}
    descriptors = {d.findtext('p:transport_id', namespaces=ns): d
                   for d in root.findall('p:transport_descriptors/p:transport_descriptor', ns)}
    types = {name: d.findtext('p:type', namespaces=ns) for name, d in descriptors.items()}
    assert sorted(types.values()) == ['SHM', 'UDPv4']
    (shm,) = [d for d in descriptors.values() if d.findtext('p:type', namespaces=ns) == 'SHM']
    assert int(shm.findtext('p:segment_size', namespaces=ns)) == SEGMENT_BYTES == 128 << 20
    (participant,) = root.findall('p:participant', ns)
    # rmw_fastrtps starts from the default participant QoS: only a default profile applies.
    assert participant.get('is_default_profile') == 'true'
    rtps = participant.find('p:rtps', ns)
    assert [t.text for t in rtps.findall('p:userTransports/p:transport_id', ns)] == \
        sorted(descriptors, key=lambda n: types[n])  # SHM first, then UDPv4
    assert rtps.findtext('p:useBuiltinTransports', namespaces=ns) == 'false'
    # Transports only: no publisher/subscriber/topic profiles that could change QoS.
    assert [child.tag.split('}')[1] for child in root] == ['transport_descriptors',
                                                           'participant']
    assert [child.tag.split('}')[1] for child in rtps] == ['userTransports',
                                                           'useBuiltinTransports']


def test_packaging_ships_the_profile_and_the_module_prints_its_path():
    """package_data and share/<pkg>/config carry it; python -m prints the path."""
    text = (ROOT / 'setup.py').read_text()
    assert "'transport/*.xml'" in text
    assert "[package_name + '/transport/fastdds_large_messages.xml']" in text
    out = subprocess.run([sys.executable, '-m', 'dr_stereo_ros.transport'], check=True,
                         capture_output=True, text=True, cwd=ROOT).stdout
    assert out == PROFILE + '\n' and Path(out.strip()).is_file()


def test_an_installed_copy_of_the_profile_counts_as_the_bundled_one(tmp_path):
    """share/dr_stereo_ros/config/... (colcon) is the same file: described as bundled."""
    copy = tmp_path / 'share' / 'fastdds_large_messages.xml'
    copy.parent.mkdir()
    copy.write_bytes(bundled_profile().read_bytes())
    settings = transport_in_force({'FASTRTPS_DEFAULT_PROFILES_FILE': str(copy)}, tmp_path)
    assert settings.source is TransportSource.BUNDLED_PROFILE and settings.setting == str(copy)
    copy.write_text(copy.read_text().replace('134217728', '4194304'))  # edited: the user's
    settings = transport_in_force({'FASTRTPS_DEFAULT_PROFILES_FILE': str(copy)}, tmp_path)
    assert settings.source is TransportSource.USER_PROFILE
    missing = transport_in_force({'FASTRTPS_DEFAULT_PROFILES_FILE': str(tmp_path / 'no.xml')})
    assert missing.source is TransportSource.USER_PROFILE
    assert missing.describe().endswith('; the file does not exist, so Fast DDS runs with its '
                                       'defaults')
