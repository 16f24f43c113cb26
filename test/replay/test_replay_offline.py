"""Offline bag replay: outputs, stamps, report and the skipped sets."""

import json

from dr_stereo_ros.commands.replay import main
from dr_stereo_ros.inference import StereoEstimator
from dr_stereo_ros.model import DRStereoConfig
from dr_stereo_ros.processing import StereoProcessor
from dr_stereo_ros.processing.messages import decode_image
from dr_stereo_ros.replay import replay_bag, ReplayError
from dr_stereo_ros.replay.references import read_output_images
import numpy as np
import pytest
from replay_bags import bag_messages, H, OUTPUTS, PERIOD, STAMP0, stamp_of, W, write_bag
import torch


@pytest.fixture(scope='module')
def estimator():
    """Return a small random network (plumbing only), one update, CPU fp32."""
    torch.manual_seed(0)
    return StereoEstimator(None, DRStereoConfig.lite(), device='cpu', precision='fp32',
                           iterations=1)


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
