"""dr-stereo-replay options: one mode only, and the live transport note."""

import sys

from dr_stereo_ros.commands.replay import main
from dr_stereo_ros.processing import Slot
from dr_stereo_ros.replay.live import bag_params_file, transport_note
from dr_stereo_ros.replay.topics import COMPRESSED_IMAGE_TYPE
import pytest
from replay_bags import BAGS


@pytest.mark.parametrize('options, named', [
    (['--params-file', 'p.yaml'], '--params-file is offline-only (not with --live): the '
                                  'running node has its own parameters'),
    (['--limit', '2'], '--limit is offline-only'),
    (['--preview', 'dir'], '--preview is offline-only'),
    (['--json'], '--json is offline-only'),
    (['--storage', 'mcap'], '--storage is offline-only'),
    (['--output-namespace', '/x'], '--output-namespace is offline-only'),
    (['--no-progress'], '--no-progress is offline-only'),
    (['--threads', '2'], '--threads is offline-only (not with --live): the running node'),
    (['--device', 'cpu'], '--device is offline-only'),
    (['--preview', 'dir', '--json', '--limit', '1'],
     '--limit, --preview and --json are offline-only'),
])
def test_live_refuses_offline_only_options_before_ros(tmp_path, capsys, monkeypatch, options,
                                                      named):
    """--live with an offline option is a usage error (exit 2) naming it; no ROS needed."""
    monkeypatch.setitem(sys.modules, 'rclpy', None)  # importing rclpy would fail
    with pytest.raises(SystemExit) as info:
        main(['--live', str(tmp_path / 'in')] + options)
    assert info.value.code == 2
    assert named in capsys.readouterr().err


@pytest.mark.parametrize('options, named', [
    (['--rate', '2'], '--rate is only for --live'),
    (['--namespace', '/s'], '--namespace is only for --live: offline, --output-namespace'),
    (['--loop', '--wait-for-subscribers', '3'],
     '--loop and --wait-for-subscribers are only for --live'),
])
def test_offline_refuses_live_only_options(tmp_path, capsys, options, named):
    """Offline with a live option is a usage error too, and nothing is written."""
    with pytest.raises(SystemExit) as info:
        main([str(tmp_path / 'in'), str(tmp_path / 'out')] + options)
    assert info.value.code == 2
    assert named in capsys.readouterr().err
    assert not (tmp_path / 'out').exists()


def test_live_transport_note_names_the_node_setting_and_the_bag_params_file():
    """Compressed bags need image_transport:=compressed; the bag's params file says so."""
    motorcycle = BAGS / 'motorcycle'
    params = bag_params_file(motorcycle)
    assert params == BAGS / 'params' / 'motorcycle.yaml'
    assert bag_params_file(next(motorcycle.glob('*.mcap'))) == params
    compressed = {Slot.LEFT_IMAGE: COMPRESSED_IMAGE_TYPE, Slot.RIGHT_IMAGE: COMPRESSED_IMAGE_TYPE}
    note = transport_note(compressed, params)
    assert note == ('publishing compressed images (.../image_rect/compressed): start the node '
                    f'with -p image_transport:=compressed or --params-file {params}')
    raw = {Slot.LEFT_IMAGE: 'sensor_msgs/msg/Image', Slot.RIGHT_IMAGE: 'sensor_msgs/msg/Image'}
    assert transport_note(raw, params).startswith('publishing raw images (.../image_rect)')
    assert '--params-file' not in transport_note(raw, params)  # it says compressed
    assert transport_note(compressed, None).endswith('-p image_transport:=compressed')
    mixed = transport_note({Slot.LEFT_IMAGE: COMPRESSED_IMAGE_TYPE,
                            Slot.RIGHT_IMAGE: 'sensor_msgs/msg/Image'})
    assert mixed.startswith('warning: the bag mixes image transports (left compressed, '
                            'right raw)')


def test_an_offline_replay_uses_every_core_unless_told():
    from dr_stereo_ros.inference.threads import usable_cores
    from dr_stereo_ros.commands.replay import build_parser, offline_threads
    args = build_parser().parse_args(['in', 'out'])
    assert args.threads is None and offline_threads(args.threads) == usable_cores()
    assert offline_threads(build_parser().parse_args(['in', 'out', '--threads', '1']).threads) == 1
