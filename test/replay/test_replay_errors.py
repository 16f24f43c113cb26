"""Offline bag replay of broken bags and failing sets: clear errors, readable outputs."""

import json
import sqlite3

from dr_stereo_ros.commands.replay import main
from dr_stereo_ros.inference import StereoEstimator
from dr_stereo_ros.model import DRStereoConfig
from dr_stereo_ros.replay import replay_bag, ReplayError
import pytest
from replay_bags import bag_messages, OUTPUTS, PERIOD, STAMP0, stamp_of, TYPESTORE, write_bag
import torch


@pytest.fixture(scope='module')
def estimator():
    """Return a small random network (plumbing only), one update, CPU fp32."""
    torch.manual_seed(0)
    return StereoEstimator(None, DRStereoConfig.lite(), device='cpu', precision='fp32',
                           iterations=1)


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


def test_a_gate_that_can_keep_nothing_is_warned_about_before_the_first_set(tmp_path, estimator):
    """Weights whose calibrated floor is above max_error_rate: one warning, in the report."""
    from dr_stereo_ros.inference.uncertainty_map import UncertaintyCalibration
    write_bag(tmp_path / 'in', frames=1)
    floored = FailingEstimator(estimator, set())
    floored.calibration = UncertaintyCalibration(u=(0.0, 1.0), p=(0.2, 1.0))
    warnings = []
    report = replay_bag(tmp_path / 'in', tmp_path / 'out', estimator=floored,
                        warn=warnings.append)
    assert report.processed == 1 and report.warnings == warnings
    assert len(warnings) == 1 and warnings[0].startswith('depth_filtered will keep no pixel')
    assert 'set max_error_rate to 0.2 or more' in warnings[0]
