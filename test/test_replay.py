"""Offline bag replay: topics, outputs, stamps, report, CLI and every error case."""

import json
from pathlib import Path
import sqlite3
import sys

from dr_stereo_ros.inference import StereoEstimator
from dr_stereo_ros.model import DRStereoConfig
from dr_stereo_ros.processing import encode_compressed, MessageClasses, Slot, StereoProcessor
from dr_stereo_ros.processing.image_codec import decode_image
from dr_stereo_ros.replay import find_stereo_topics, replay_bag, ReplayError, TopicChoice
from dr_stereo_ros.replay.bag import BagWriter, jazzy_typestore
from dr_stereo_ros.replay.cli import main
from dr_stereo_ros.replay.live import bag_params_file, transport_note
from dr_stereo_ros.replay.references import (compare_to_reference, load_reference,
                                             read_output_images, save_reference, TOLERANCES)
from dr_stereo_ros.replay.topics import COMPRESSED_IMAGE_TYPE
import numpy as np
import pytest
from rosbags.rosbag2 import Reader
from stereo_messages import header, image_msg, motorcycle_infos, textured_pair
import torch

BAGS = Path(__file__).resolve().parent.parent / 'bags'
H, W = 48, 64
STAMP0 = 1_000 * 1_000_000_000
PERIOD = 100_000_000
TYPESTORE = jazzy_typestore()
CLASSES = MessageClasses.from_typestore(TYPESTORE)
OUTPUTS = ('disparity', 'uncertainty', 'depth/image_rect', 'depth/camera_info',
           'depth_filtered/image_rect', 'depth_filtered/camera_info')


@pytest.fixture(scope='module')
def estimator():
    """Return a small random network (plumbing only), one update, CPU fp32."""
    torch.manual_seed(0)
    return StereoEstimator(None, DRStereoConfig.lite(), device='cpu', precision='fp32',
                           iterations=1)


def write_bag(path, frames=3, storage='mcap', compressed=False, right_size=None,
              skip=(), extra=None, order=None, drop=(), right_offset_ns=0):
    """
    Write a small stereo bag under /cam; return its left-image log times.

    ``right_size`` maps frame index to a (h, w) right image size; ``skip`` names
    inputs to leave out ('right', 'left_info', ...); ``extra`` is (topic, msg);
    ``order`` lists the frame indices to write (default ``range(frames)``; a
    repeated index goes back in time); ``drop`` holds (frame index, input name)
    messages to leave out; ``right_offset_ns`` shifts the right stamps.
    """
    writer = BagWriter(path, storage, TYPESTORE)
    left_px, right_px = textured_pair(H, W)
    suffix = '/compressed' if compressed else ''
    log_times = []
    log_base = STAMP0
    try:
        for n, i in enumerate(range(frames) if order is None else order):
            stamp = STAMP0 + i * PERIOD
            right_stamp = stamp + right_offset_ns
            left_info, _ = motorcycle_infos(CLASSES, H, W, stamp)
            _, right_info = motorcycle_infos(CLASSES, H, W, right_stamp)
            right = right_px
            if right_size and i in right_size:
                right = np.zeros(right_size[i] + (3,), np.uint8)
            msgs = {'left_info': ('/cam/left/camera_info', left_info),
                    'right_info': ('/cam/right/camera_info', right_info),
                    'left': ('/cam/left/image_rect' + suffix, image(left_px, stamp, compressed)),
                    'right': ('/cam/right/image_rect' + suffix,
                              image(right, right_stamp, compressed))}
            log_stamp = log_base + n * PERIOD  # log times always increase
            for k, (name, (topic, msg)) in enumerate(msgs.items()):
                if name not in skip and (i, name) not in drop:
                    writer.write(topic, msg, log_stamp + 1_000_000 * (k + 1))
            log_times.append(log_stamp + 3_000_000)
            if extra is not None:
                writer.write(extra[0], extra[1], log_stamp + 9_000_000)
    finally:
        writer.close()
    return log_times


def image(pixels, stamp, compressed):
    """Return an rgb8 Image (or png CompressedImage) typestore message."""
    if not compressed:
        return image_msg(CLASSES, pixels, 'rgb8', stamp, 'left_optical')
    fmt, data = encode_compressed(pixels, 'rgb8', 'png')
    return TYPESTORE.types['sensor_msgs/msg/CompressedImage'](
        header=header(CLASSES, stamp, 'left_optical'), format=fmt,
        data=np.frombuffer(data, np.uint8).copy())


def bag_messages(path):
    """Return {topic: [(log time, message)]} of a bag (it must open: readable)."""
    out = {}
    with Reader(path) as reader:
        for conn, log_time, data in reader.messages():
            msg = TYPESTORE.deserialize_cdr(data, conn.msgtype)
            out.setdefault(conn.topic, []).append((log_time, msg))
    return out


def stamp_of(msg):
    """Return a message's header stamp in ns."""
    return msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec


def test_topics_found_from_types_and_names():
    """Rectified beats raw, raw beats compressed, infos follow their image's prefix."""
    available = {
        '/a/left/image_raw': 'sensor_msgs/msg/Image',
        '/a/left/image_rect': 'sensor_msgs/msg/Image',
        '/a/left/image_rect/compressed': 'sensor_msgs/msg/CompressedImage',
        '/a/right/image_rect/compressed': 'sensor_msgs/msg/CompressedImage',
        '/a/left/camera_info': 'sensor_msgs/msg/CameraInfo',
        '/b/left/camera_info': 'sensor_msgs/msg/CameraInfo',
        '/a/right/camera_info': 'sensor_msgs/msg/CameraInfo',
        '/a/leftover': 'std_msgs/msg/String',
    }
    topics = find_stereo_topics(available)
    assert topics.left_image == '/a/left/image_rect'
    assert topics.right_image == '/a/right/image_rect/compressed'
    assert topics.left_info == '/a/left/camera_info'
    assert topics.right_type == 'sensor_msgs/msg/CompressedImage'
    assert topics.namespace() == '/a'
    chosen = find_stereo_topics(available, TopicChoice(left_image='/a/left/image_raw'))
    assert chosen.left_image == '/a/left/image_raw'


@pytest.mark.parametrize('available, choice, message', [
    ({'/l/image': 'sensor_msgs/msg/Image'}, TopicChoice(), 'no left image topic found'),
    ({'/left/a': 'sensor_msgs/msg/Image', '/left/b': 'sensor_msgs/msg/Image',
      '/right/a': 'sensor_msgs/msg/Image'}, TopicChoice(), 'several left image topics'),
    ({'/x': 'std_msgs/msg/String'}, TopicChoice(left_image='/x'), "message type 'std_msgs"),
    ({}, TopicChoice(right_info='/nope'), "'/nope' (--right-info-topic) is not in the bag"),
])
def test_topic_errors_say_what_and_which_flag(available, choice, message):
    """Missing, ambiguous or mistyped topics give an actionable error."""
    with pytest.raises(ReplayError, match='--') as info:
        find_stereo_topics(available, choice)
    assert message in str(info.value)


@pytest.mark.parametrize('storage, compressed', [('mcap', False), ('sqlite3', True)])
def test_replay_writes_every_output_with_input_stamps(tmp_path, estimator, storage,
                                                      compressed):
    """Each synced set gives every output, stamped as its input, at its log time."""
    log_times = write_bag(tmp_path / 'in', storage=storage, compressed=compressed)
    report = replay_bag(tmp_path / 'in', tmp_path / 'out', estimator=estimator,
                        preview_dir=tmp_path / 'previews')
    assert (report.pairs, report.processed, report.skipped) == (3, 3, {})
    assert report.storage == storage and report.output_namespace == '/cam'
    assert report.outputs_written == {f'/cam/{o}': 3 for o in OUTPUTS}
    msgs = bag_messages(tmp_path / 'out')
    assert sorted(msgs) == sorted(f'/cam/{o}' for o in OUTPUTS)
    for topic, items in msgs.items():
        assert [t for t, _ in items] == log_times, topic
        assert [stamp_of(m) for _, m in items] == [STAMP0 + i * PERIOD for i in range(3)]
    depth = decode_image(msgs['/cam/depth/image_rect'][0][1]).pixels
    assert depth.shape == (H, W)
    assert next((tmp_path / 'out').glob('*.mcap' if storage == 'mcap' else '*.db3'))
    names = sorted(p.name for p in (tmp_path / 'previews').iterdir())
    assert len(names) == 9 and names[0] == '000000_depth.png'
    frames = read_output_images(tmp_path / 'out', '/cam')
    assert sorted(frames['disparity']) == [STAMP0 + i * PERIOD for i in range(3)]


def test_cli_json_report_limit_and_storage(tmp_path, capsys):
    """The CLI prints a JSON report; --limit stops early; --storage overrides."""
    write_bag(tmp_path / 'in', frames=3, storage='sqlite3')
    params = tmp_path / 'p.yaml'
    params.write_text('dr_stereo_node:\n  ros__parameters:\n    iterations: 1\n'
                      '    device: cpu\n    precision: fp32\n')
    rc = main([str(tmp_path / 'in'), str(tmp_path / 'out'), '--params-file', str(params),
               '--limit', '2', '--storage', 'mcap', '--json', '--output-namespace', '/x'])
    captured = capsys.readouterr()
    assert rc == 0, captured.err
    report = json.loads(captured.out)
    assert report['pairs'] == 2 and report['processed'] == 2 and report['storage'] == 'mcap'
    assert report['outputs_written']['/x/disparity'] == 2
    assert report['settings']['iterations'] == 1 and report['seconds_per_pair'] > 0
    assert list((tmp_path / 'out').glob('*.mcap'))


def test_mismatched_sizes_skip_that_set_only(tmp_path, estimator):
    """A set with left/right size mismatch is skipped with its reason; others go on."""
    write_bag(tmp_path / 'in', right_size={1: (H, W + 8)})
    report = replay_bag(tmp_path / 'in', tmp_path / 'out', estimator=estimator)
    assert (report.pairs, report.processed) == (3, 2)
    assert report.skipped == {'size_mismatch': 1}
    assert len(bag_messages(tmp_path / 'out')['/cam/disparity']) == 2


def test_no_usable_set_is_an_error_with_a_readable_empty_bag(tmp_path, estimator, capsys):
    """When every set is rejected the replay fails, and the output bag still opens."""
    write_bag(tmp_path / 'in', frames=2, right_size={0: (H + 2, W), 1: (H + 2, W)})
    with pytest.raises(ReplayError, match='none of the 2 synchronised sets') as info:
        replay_bag(tmp_path / 'in', tmp_path / 'out', estimator=estimator)
    assert info.value.report.skipped == {'size_mismatch': 2}
    assert bag_messages(tmp_path / 'out') == {}


@pytest.mark.parametrize('storage', ['mcap', 'sqlite3'])
def test_truncated_bag_is_a_clear_error_and_the_partial_output_is_readable(
        tmp_path, estimator, storage):
    """A bag cut short gives an error naming it; what was written stays readable."""
    write_bag(tmp_path / 'in', frames=6, storage=storage)
    data_file = next(p for p in (tmp_path / 'in').iterdir() if p.suffix in ('.mcap', '.db3'))
    data = data_file.read_bytes()
    data_file.write_bytes(data[:len(data) * 2 // 3])
    with pytest.raises(ReplayError, match='corrupt or truncated') as info:
        replay_bag(tmp_path / 'in', tmp_path / 'out', estimator=estimator)
    assert str(tmp_path / 'in') in str(info.value)
    if (tmp_path / 'out').exists():
        written = bag_messages(tmp_path / 'out')
        assert info.value.report.outputs_written == {t: len(m) for t, m in written.items()}


def test_missing_topic_and_unknown_type_fail_through_the_cli(tmp_path, capsys):
    """Exit code 1 and a message that names the topic, the type and the flag."""
    string = TYPESTORE.types['std_msgs/msg/String'](data='hello')
    write_bag(tmp_path / 'in', frames=1, skip=('right',), extra=('/cam/note', string))
    assert main([str(tmp_path / 'in'), str(tmp_path / 'out'), '--no-progress']) == 1
    err = capsys.readouterr().err
    assert 'no right image topic found' in err and '--right-topic' in err
    assert main([str(tmp_path / 'in'), str(tmp_path / 'out2'), '--right-topic',
                 '/cam/note']) == 1
    err = capsys.readouterr().err
    assert "'/cam/note' (--right-topic) has message type 'std_msgs/msg/String'" in err
    assert not (tmp_path / 'out').exists() and not (tmp_path / 'out2').exists()


def test_unusable_paths(tmp_path, estimator, capsys):
    """A missing input, a directory that is no bag, an existing output."""
    with pytest.raises(ReplayError, match='does not exist'):
        replay_bag(tmp_path / 'nothing', tmp_path / 'out', estimator=estimator)
    (tmp_path / 'empty').mkdir()
    with pytest.raises(ReplayError, match='no .mcap or .db3 file'):
        replay_bag(tmp_path / 'empty', tmp_path / 'out', estimator=estimator)
    write_bag(tmp_path / 'in', frames=1)
    (tmp_path / 'out').mkdir()
    with pytest.raises(ReplayError, match='exists already'):
        replay_bag(tmp_path / 'in', tmp_path / 'out', estimator=estimator)
    with pytest.raises(SystemExit):
        main([str(tmp_path / 'in')])
    assert 'OUTPUT_BAG is required' in capsys.readouterr().err


def test_missing_camera_info_topic(tmp_path, estimator):
    """A bag without one of the camera_info topics is an error naming it and the flag."""
    write_bag(tmp_path / 'in', frames=2, skip=('right_info',))
    with pytest.raises(ReplayError, match='no right camera_info topic found.*--right-info'):
        replay_bag(tmp_path / 'in', tmp_path / 'out', estimator=estimator)


def test_unpaired_stamps_are_an_error_with_the_sync_hint(tmp_path, estimator):
    """Right stamps 3 ms late never pair exactly: the error says which setting to change."""
    write_bag(tmp_path / 'in', frames=2, right_offset_ns=3_000_000)
    with pytest.raises(ReplayError, match='no synchronised stereo set') as info:
        replay_bag(tmp_path / 'in', tmp_path / 'out', estimator=estimator)
    assert 'set approximate_sync: true' in str(info.value)
    report = info.value.report
    assert report.pairs == 0 and report.skipped['unmatched_image'] == 4
    assert report.messages_read == {'/cam/left/image_rect': 2, '/cam/right/image_rect': 2,
                                    '/cam/left/camera_info': 2, '/cam/right/camera_info': 2}


def test_stamps_going_back_are_counted_and_replay_goes_on(tmp_path, estimator):
    """A bag that loops (stamps 0, 1, 2, 0, 1): the jump is counted, every frame replays."""
    write_bag(tmp_path / 'in', order=(0, 1, 2, 0, 1))
    report = replay_bag(tmp_path / 'in', tmp_path / 'out', estimator=estimator)
    assert report.skipped == {'time_jump_backwards': 1}
    assert (report.pairs, report.processed) == (5, 5)


def test_sets_without_their_camera_info_give_uncertainty_only(tmp_path, estimator):
    """Frame 1's infos are missing: it is replayed (uncertainty), its issue counted."""
    write_bag(tmp_path / 'in', drop={(1, 'left_info'), (1, 'right_info')})
    report = replay_bag(tmp_path / 'in', tmp_path / 'out', estimator=estimator)
    assert (report.pairs, report.processed) == (3, 3)
    assert report.issues == {'camera_info_missing': 1}
    msgs = bag_messages(tmp_path / 'out')
    assert len(msgs['/cam/uncertainty']) == 3
    depth_stamps = [stamp_of(m) for _, m in msgs['/cam/depth/image_rect']]
    assert depth_stamps == [STAMP0, STAMP0 + 2 * PERIOD]


def test_replayed_outputs_equal_the_processing_core(tmp_path, estimator):
    """The bag holds exactly what StereoProcessor gives for the same messages."""
    write_bag(tmp_path / 'in', frames=1)
    replay_bag(tmp_path / 'in', tmp_path / 'out', estimator=estimator)
    inputs = {topic: items[0][1] for topic, items in bag_messages(tmp_path / 'in').items()}
    result = StereoProcessor(estimator).process(
        inputs['/cam/left/image_rect'], inputs['/cam/right/image_rect'],
        inputs['/cam/left/camera_info'], inputs['/cam/right/camera_info'])
    written = bag_messages(tmp_path / 'out')
    np.testing.assert_array_equal(
        decode_image(written['/cam/depth/image_rect'][0][1]).pixels, result.depth)
    np.testing.assert_array_equal(
        decode_image(written['/cam/uncertainty'][0][1]).pixels, result.uncertainty)
    np.testing.assert_array_equal(
        decode_image(written['/cam/disparity'][0][1].image).pixels, result.disparity)


def test_reference_round_trip_and_tolerances(tmp_path):
    """References store a sub-sampled grid; small float noise passes, a real change fails."""
    rng = np.random.default_rng(0)
    stamps = [STAMP0, STAMP0 + PERIOD]
    frames = {name: {s: rng.uniform(1, 50, (6, 8)).astype(np.float32) for s in stamps}
              for name in ('disparity', 'uncertainty', 'depth')}
    frames['depth'][STAMP0][0, 0] = np.nan
    path = save_reference(tmp_path / 'r.npz', frames, stamps[:1], stride=2,
                          metadata={'weights': 'w.pt'})
    reference = load_reference(path)
    assert reference.images['disparity'].shape == (1, 3, 4)
    assert reference.metadata == {'weights': 'w.pt'}
    scores = compare_to_reference(frames, reference)
    assert all(v == 1.0 for per in scores.values() for v in per.values())
    noisy = {n: {s: a + np.float32(1e-5) for s, a in f.items()} for n, f in frames.items()}
    assert compare_to_reference(noisy, reference)['disparity'][STAMP0] == 1.0
    shifted = {n: {s: a + np.float32(0.01) for s, a in f.items()} for n, f in frames.items()}
    assert compare_to_reference(shifted, reference)['disparity'][STAMP0] == 0.0
    assert TOLERANCES['depth'].agreement(np.zeros((2, 2)), np.full((2, 2), np.nan)) == 0.0
    with pytest.raises(FileNotFoundError, match='make_sample_bags.py --references'):
        load_reference(tmp_path / 'missing.npz')


def test_corrupt_message_mid_bag_keeps_the_outputs_written_so_far(tmp_path, estimator):
    """A message that does not deserialize stops the replay; earlier outputs stay readable."""
    write_bag(tmp_path / 'in', frames=3, storage='sqlite3')
    database = next((tmp_path / 'in').glob('*.db3'))
    with sqlite3.connect(database) as db:
        topic_id = db.execute("SELECT id FROM topics WHERE name = '/cam/right/image_rect'"
                              ).fetchone()[0]
        last = db.execute('SELECT MAX(id) FROM messages WHERE topic_id = ?',
                          (topic_id,)).fetchone()[0]
        db.execute('UPDATE messages SET data = ? WHERE id = ?', (b'\x00\x01\x00\x00\x07', last))
    with pytest.raises(ReplayError, match='corrupt message on /cam/right/image_rect') as info:
        replay_bag(tmp_path / 'in', tmp_path / 'out', estimator=estimator)
    assert info.value.report.processed == 2
    written = bag_messages(tmp_path / 'out')
    assert {t: len(m) for t, m in written.items()} == {f'/cam/{o}': 2 for o in OUTPUTS}


class FailingEstimator:
    """Delegate to a real estimator, but raise RuntimeError on the calls in ``fail_on``."""

    def __init__(self, inner, fail_on):
        """Wrap ``inner``; ``fail_on`` holds 0-based ``estimate`` call numbers."""
        self.inner = inner
        self.fail_on = set(fail_on)
        self.calls = 0

    def __getattr__(self, name):
        """Return the wrapped estimator's attribute."""
        return getattr(self.inner, name)

    def estimate(self, left, right):
        """Estimate like the wrapped estimator, or fail like a CUDA out-of-memory."""
        call, self.calls = self.calls, self.calls + 1
        if call in self.fail_on:
            raise RuntimeError(f'CUDA out of memory (simulated, call {call})')
        return self.inner.estimate(left, right)


def test_unexpected_error_in_one_set_is_counted_and_the_replay_goes_on(tmp_path, estimator):
    """A RuntimeError on one set skips it as processing_error, logged with its type."""
    write_bag(tmp_path / 'in', frames=3)
    warnings = []
    report = replay_bag(tmp_path / 'in', tmp_path / 'out',
                        estimator=FailingEstimator(estimator, {1}), warn=warnings.append)
    assert (report.pairs, report.processed) == (3, 2)
    assert report.skipped == {'processing_error': 1}
    assert report.outputs_written == {f'/cam/{o}': 2 for o in OUTPUTS}
    msgs = bag_messages(tmp_path / 'out')
    assert [stamp_of(m) for _, m in msgs['/cam/disparity']] == [STAMP0, STAMP0 + 2 * PERIOD]
    assert len(warnings) == 1
    assert f'stamp {STAMP0 + PERIOD} ns' in warnings[0]
    assert 'RuntimeError: CUDA out of memory (simulated, call 1)' in warnings[0]
    assert 'processing_error' in report.summary()


def test_processing_errors_are_logged_first_n_and_counted_in_the_cli_json(
        tmp_path, estimator, capsys, monkeypatch):
    """Through the CLI: exit 0, every error counted in the JSON, only the first few logged."""
    from dr_stereo_ros.replay import offline
    write_bag(tmp_path / 'in', frames=6)
    failing = FailingEstimator(estimator, {0, 1, 2, 3, 4})
    monkeypatch.setattr(offline, 'create_estimator', lambda *args, **kwargs: failing)
    rc = main([str(tmp_path / 'in'), str(tmp_path / 'out'), '--json'])
    captured = capsys.readouterr()
    assert rc == 0, captured.err
    report = json.loads(captured.out)
    assert report['skipped'] == {'processing_error': 5} and report['processed'] == 1
    assert captured.err.count('RuntimeError') == offline.MAX_ERROR_LOGS
    assert 'further processing errors are only counted' in captured.err
    failing.fail_on = set(range(100))
    failing.calls = 0
    assert main([str(tmp_path / 'in'), str(tmp_path / 'out2'), '--no-progress']) == 1
    captured = capsys.readouterr()
    assert 'none of the 6 synchronised sets could be processed: processing_error x6' \
        in captured.err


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
