"""``dr-stereo-adapt`` end to end on tiny inputs: outputs, metadata, errors, Ctrl-C."""

import json
from pathlib import Path

from dr_stereo_ros.adaptation import loop, output, run
from dr_stereo_ros.adaptation.errors import ExitCode
from dr_stereo_ros.adaptation.guard import GuardVerdict
from dr_stereo_ros.adaptation.inputs import load_frames, tree_sha256
from dr_stereo_ros.commands.adapt import main
from dr_stereo_ros.data.synthetic.domain_shift import (DomainShift, render_shifted,
                                                       write_shifted_folder)
from dr_stereo_ros.inference import BUNDLED_WEIGHTS, StereoEstimator, ToneCorrection
from dr_stereo_ros.inference.tone_correction import METADATA_KEY as TONE_KEY
from dr_stereo_ros.inference.uncertainty_map import METADATA_KEY
from dr_stereo_ros.model.checkpoint import load_checkpoint, read_checkpoint
from dr_stereo_ros.processing import MessageClasses, StereoCalibration
from dr_stereo_ros.processing.messages import header_message, HeaderData, image_message
from dr_stereo_ros.replay.bag import BagWriter, jazzy_typestore
import numpy as np
import pytest

H, W = 32, 64
FAST = ['--steps', '2', '--crop', '32', '64', '--check-every', '1', '--no-progress',
        '--json', '--minutes', '5']


@pytest.fixture(scope='module')
def folder(tmp_path_factory):
    """Return a folder of 2 shifted pairs (32x64)."""
    root = tmp_path_factory.mktemp('pairs')
    write_shifted_folder(root, DomainShift(), 2, seed=3, height=H, width=W,
                         max_disparity=16.0)
    return root


def write_bag(path, pairs, topics=('/cam/left/image_rect', '/cam/right/image_rect')):
    """Write ``pairs`` with their camera_infos to a new mcap bag."""
    typestore = jazzy_typestore()
    classes = MessageClasses.from_typestore(typestore)
    writer = BagWriter(path, 'mcap', typestore)
    try:
        for i, (left, right) in enumerate(pairs):
            stamp = (1000 + i) * 1_000_000_000
            calib = StereoCalibration(fx=80.0, fy=80.0, cx_left=31.5, cx_right=31.5, cy=15.5,
                                      baseline=0.1, width=left.shape[1],
                                      height=left.shape[0])
            for side, topic, pixels in (('left', topics[0], left), ('right', topics[1], right)):
                header = HeaderData(1000 + i, 0, f'{side}_optical')
                roi = classes.region_of_interest(x_offset=0, y_offset=0, height=0, width=0,
                                                 do_rectify=False)
                info = classes.camera_info(
                    header=header_message(classes, header), height=calib.height,
                    width=calib.width, distortion_model='plumb_bob',
                    d=classes.float64_sequence(np.zeros(5)),
                    k=calib.intrinsics(side).reshape(-1), r=np.eye(3).reshape(-1),
                    p=calib.projection(side).reshape(-1), binning_x=0, binning_y=0, roi=roi)
                writer.write(f'/cam/{side}/camera_info', info, stamp + 1)
                writer.write(topic, image_message(classes, header, pixels, 'rgb8'), stamp + 2)
    finally:
        writer.close()
    return path


def shifted_pairs(count, height=H, width=W):
    """Return ``count`` shifted (left, right) pairs."""
    samples = [render_shifted(DomainShift(), 9, i, height=height, width=width,
                              max_disparity=16.0) for i in range(count)]
    return [(s.left, s.right) for s in samples]


def accept_everything(monkeypatch):
    """
    Make the guard accept every step (plumbing tests: the weights barely move).

    The tone correction, fitted by default, is refused, so that these tests do not
    hang on the real verdict about two tiny pairs.
    """
    verdicts(monkeypatch, tone_alone=False, steps=True)


def test_folder_adapts_into_a_normal_checkpoint_with_provenance(folder, tmp_path,
                                                                monkeypatch, capsys):
    verdicts(monkeypatch, tone_alone=False, steps=True)
    out = tmp_path / 'adapted.pt'
    assert main([str(folder), '--output', str(out)] + FAST) == ExitCode.WRITTEN
    report = json.loads(capsys.readouterr().out)
    assert report['output'] == str(out) and report['steps'] == 2
    assert report['step_kept'] in (1, 2) and report['calibration_dropped'] is True
    # The tone correction is fitted by default, and not kept when refused.
    assert report['tone_fit']['accepted'] is False and report['tone_kept'] is False
    meta = read_checkpoint(out)['metadata']
    record = meta['adaptation']
    assert record['inputs'] == [{'path': str(folder), 'kind': 'folder',
                                 'sha256': tree_sha256(folder), 'frames': 2}]
    assert record['frames_held_back'] == ['0001.png']
    assert record['settings']['steps'] == 2 and record['steps_run'] == 2
    assert record['step_kept'] == report['step_kept']
    assert record['guard']['accepted'] is True
    # The bundled weights' calibration was fitted on them: not carried over.
    assert METADATA_KEY not in meta and 'uncertainty_calibration_dropped' in meta
    estimator = StereoEstimator(out, device='cpu', precision='fp32')
    assert estimator.calibration is None
    left, right = shifted_pairs(1)[0]
    result = estimator.estimate(left, right)
    assert result.disparity.shape == (H, W) and np.isfinite(result.disparity).all()
    model, _ = load_checkpoint(out)
    assert model.config.valid_iters == 1
    assert not list(tmp_path.glob('*.tmp'))


def verdicts(monkeypatch, *, tone_alone, steps):
    """Make the guard accept (or refuse) the tone correction alone and the steps."""
    def fixed(accepted):
        return lambda initial, adapted, tolerance: GuardVerdict(
            accepted, initial, adapted, () if accepted else ('refused by the test',))

    monkeypatch.setattr(run, 'judge', fixed(tone_alone))
    monkeypatch.setattr(loop, 'judge', fixed(steps))


def test_an_accepted_tone_correction_alone_ships_with_the_initial_weights(folder, tmp_path,
                                                                          monkeypatch, capsys):
    verdicts(monkeypatch, tone_alone=True, steps=False)
    out = tmp_path / 'toned.pt'
    options = FAST + ['--tone-correction']
    assert main([str(folder), '--output', str(out)] + options) == ExitCode.WRITTEN
    report = json.loads(capsys.readouterr().out)
    assert report['step_kept'] == 0 and report['tone_kept'] is True
    assert report['tone_fit']['accepted'] is True and report['calibration_dropped'] is True
    meta = read_checkpoint(out)['metadata']
    tone = ToneCorrection.from_metadata(meta)
    assert tone is not None and not tone.is_identity
    assert meta['adaptation']['tone_fit']['accepted'] is True
    # The weights are the initial ones, but their inputs changed: the map is stale.
    assert METADATA_KEY not in meta and 'uncertainty_calibration_dropped' in meta
    adapted = StereoEstimator(out, device='cpu', precision='fp32')
    start = StereoEstimator(BUNDLED_WEIGHTS, device='cpu', precision='fp32', calibrate=False)
    assert adapted.tone_correction == tone and start.tone_correction is None
    left, right = shifted_pairs(1)[0]
    assert np.array_equal(adapted.estimate(left, right).disparity,
                          start.estimate(*tone.apply(left, right)).disparity)


def test_no_tone_correction_skips_the_fit(folder, tmp_path, monkeypatch, capsys):
    verdicts(monkeypatch, tone_alone=True, steps=True)
    out = tmp_path / 'steps.pt'
    options = FAST + ['--no-tone-correction']
    assert main([str(folder), '--output', str(out)] + options) == ExitCode.WRITTEN
    report = json.loads(capsys.readouterr().out)
    assert report['tone_fit'] is None and report['tone_kept'] is False
    meta = read_checkpoint(out)['metadata']
    assert TONE_KEY not in meta and meta['adaptation']['settings']['tone_correction'] is False


def test_a_refused_tone_correction_is_not_written(folder, tmp_path, monkeypatch, capsys):
    verdicts(monkeypatch, tone_alone=False, steps=True)
    out = tmp_path / 'steps.pt'
    assert main([str(folder), '--output', str(out)] + FAST) == ExitCode.WRITTEN
    report = json.loads(capsys.readouterr().out)
    assert report['tone_fit']['accepted'] is False and report['tone_kept'] is False
    assert report['step_kept'] in (1, 2)
    meta = read_checkpoint(out)['metadata']
    assert TONE_KEY not in meta and meta['adaptation']['tone_fit']['accepted'] is False
    assert 'uncertainty_calibration_dropped' in meta


def test_an_accepted_tone_correction_is_written_when_no_step_fits_the_budget(
        folder, tmp_path, monkeypatch, capsys):
    verdicts(monkeypatch, tone_alone=True, steps=True)
    out = tmp_path / 'toned.pt'
    options = FAST + ['--tone-correction', '--minutes', '0.0001']
    assert main([str(folder), '--output', str(out)] + options) == ExitCode.WRITTEN
    report = json.loads(capsys.readouterr().out)
    assert report['steps'] == 0 and report['stop'] == 'time' and report['step_kept'] == 0
    assert ToneCorrection.from_metadata(read_checkpoint(out)['metadata']) is not None


def test_ctrl_c_during_the_tone_fit_writes_nothing(folder, tmp_path, monkeypatch):
    def interrupted(*args, **kwargs):
        raise KeyboardInterrupt

    monkeypatch.setattr(run, 'fit_tone_correction', interrupted)
    out = tmp_path / 'out.pt'
    options = FAST + ['--tone-correction']
    assert main([str(folder), '--output', str(out)] + options) == ExitCode.INTERRUPTED
    assert list(tmp_path.iterdir()) == []


def test_bag_input_uses_the_replay_topic_discovery(tmp_path):
    bag = write_bag(tmp_path / 'bag', shifted_pairs(2))
    frames, sources = load_frames([bag])
    assert [f.name for f in frames] == ['stamp 1000000000000', 'stamp 1001000000000']
    assert frames[0].size == (H, W) and sources[0].kind == 'bag'
    assert np.array_equal(frames[1].left, shifted_pairs(2)[1][0])


@pytest.mark.parametrize('case, message', [
    ('missing', 'does not exist'),
    ('not_an_input', 'neither a rosbag2 bag'),
    ('empty_bag', 'nothing to adapt on'),
    ('no_stereo_topics', 'no left image topic found'),
    ('mixed_sizes', 'different sizes'),
])
def test_unusable_input_is_a_clear_error_with_exit_code_1(tmp_path, folder, capsys, case,
                                                          message):
    inputs = {'missing': lambda: [tmp_path / 'nope'],
              'not_an_input': lambda: [tmp_path],
              'empty_bag': lambda: [write_bag(tmp_path / 'b', [])],
              'no_stereo_topics': lambda: [write_bag(tmp_path / 'b', shifted_pairs(1),
                                                     topics=('/a/image', '/b/image'))],
              'mixed_sizes': lambda: [folder, write_bag(tmp_path / 'b',
                                                        shifted_pairs(1, 32, 96))]}[case]()
    out = tmp_path / 'out.pt'
    code = main([str(p) for p in inputs] + ['--output', str(out)] + FAST)
    assert code == ExitCode.BAD_INPUT
    assert message in capsys.readouterr().err
    assert not out.exists()


@pytest.mark.parametrize('options', [['--minutes', '0.0001'], ['--steps', '0']])
def test_a_budget_too_small_for_one_step_is_exit_code_3(folder, tmp_path, capsys, monkeypatch,
                                                        options):
    verdicts(monkeypatch, tone_alone=False, steps=True)  # nothing accepted before the loop
    out = tmp_path / 'out.pt'
    assert main([str(folder), '--output', str(out)] + FAST + options) == ExitCode.BUDGET
    err = capsys.readouterr().err
    assert 'too small' in err or 'steps must be >= 1' in err
    assert not out.exists()


def test_existing_output_needs_overwrite(folder, tmp_path):
    out = tmp_path / 'out.pt'
    out.write_bytes(b'keep')
    with pytest.raises(SystemExit) as exc:
        main([str(folder), '--output', str(out)] + FAST)
    assert exc.value.code == ExitCode.USAGE and out.read_bytes() == b'keep'


def interrupt_at(monkeypatch, call):
    """Make the ``call``-th loss evaluation raise KeyboardInterrupt (Ctrl-C)."""
    real = loop.adaptation_loss
    calls = []

    def loss(*args, **kwargs):
        calls.append(1)
        if len(calls) == call:
            raise KeyboardInterrupt
        return real(*args, **kwargs)

    monkeypatch.setattr(loop, 'adaptation_loss', loss)


def test_ctrl_c_before_any_accepted_state_writes_nothing(folder, tmp_path, monkeypatch):
    accept_everything(monkeypatch)
    interrupt_at(monkeypatch, 1)
    out = tmp_path / 'out.pt'
    assert main([str(folder), '--output', str(out)] + FAST) == ExitCode.INTERRUPTED
    assert list(tmp_path.iterdir()) == []


def test_ctrl_c_writes_the_best_state_so_far(folder, tmp_path, monkeypatch):
    accept_everything(monkeypatch)
    interrupt_at(monkeypatch, 2)
    out = tmp_path / 'out.pt'
    options = FAST[:]
    options[1] = '5'
    assert main([str(folder), '--output', str(out)] + options) == ExitCode.INTERRUPTED
    record = read_checkpoint(out)['metadata']['adaptation']
    assert record['stop'] == 'interrupted' and record['step_kept'] == 1
    assert [p.name for p in tmp_path.iterdir()] == ['out.pt']


def test_ctrl_c_while_writing_leaves_no_partial_file(folder, tmp_path, monkeypatch):
    accept_everything(monkeypatch)
    real = output.save_checkpoint

    def interrupted_save(path, *args, **kwargs):
        Path(path).write_bytes(b'partial')
        raise KeyboardInterrupt

    monkeypatch.setattr(output, 'save_checkpoint', interrupted_save)
    out = tmp_path / 'out.pt'
    assert main([str(folder), '--output', str(out)] + FAST) == ExitCode.REFUSED
    assert list(tmp_path.iterdir()) == []
    assert real is not interrupted_save
