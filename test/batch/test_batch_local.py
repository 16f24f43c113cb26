"""dr-stereo-batch on local worker processes: equal to replay, faults, resume, CLI."""

import functools
import json
from pathlib import Path
import shutil

from batch_stubs import bag_bytes, make_dying_stub, make_stub, StubEstimator, write_long_bag
from dr_stereo_ros.batch.local import LocalEngine
from dr_stereo_ros.batch.runner import BatchRun, WORK_DIR
from dr_stereo_ros.batch.summary import BagStatus
from dr_stereo_ros.batch.work import BatchSettings
from dr_stereo_ros.commands.batch import main as batch_main
from dr_stereo_ros.replay import replay_bag
import pytest

BAGS = Path(__file__).resolve().parents[2] / 'bags'
SETTINGS = BatchSettings()


class Shared:
    """An engine kept open across batches (BatchRun closes engines it is given)."""

    def __init__(self, engine):
        """Wrap ``engine``."""
        self.engine = engine
        self.workers = engine.workers

    def __getattr__(self, name):
        """Pass the engine's methods on."""
        return getattr(self.engine, name)

    def close(self):
        """Keep the workers."""


@pytest.fixture(scope='module')
def engine():
    """Return two stub workers for the module."""
    with LocalEngine(2, SETTINGS, make_stub) as local:
        yield Shared(local)


@pytest.fixture(scope='module')
def bags(tmp_path_factory):
    """Return the two sample bags and a generated 23-set bag."""
    long_bag = write_long_bag(tmp_path_factory.mktemp('long') / 'long', sets=23)
    return [BAGS / 'motorcycle', BAGS / 'synthetic', long_bag]


@pytest.fixture(scope='module')
def expected(bags, tmp_path_factory):
    """Return {name: messages} of a single replay of each bag with the stub."""
    out = tmp_path_factory.mktemp('replays')
    messages = {}
    for bag in bags:
        previews = out / 'previews' if bag.name == 'long' else None
        replay_bag(bag, out / bag.name, estimator=StubEstimator(), warn=lambda m: None,
                   preview_dir=previews)
        messages[bag.name] = bag_bytes(out / bag.name)
    messages['previews'] = {p.name: p.read_bytes() for p in (out / 'previews').iterdir()}
    return messages


def run(inputs, out, engine, settings=SETTINGS, **kwargs):
    """Run a batch of ``inputs`` into ``out`` on ``engine``; return the summary."""
    kwargs.setdefault('chunk_sets', 5)
    return BatchRun([str(i) for i in inputs], str(out), settings, **kwargs).run(
        lambda: engine)


def test_two_workers_write_what_replay_writes(bags, expected, engine, tmp_path):
    """Per bag and per chunk of a long bag: the bytes, stamps and order of a replay."""
    summary = run(bags[2:], tmp_path / 'out', engine,
                  BatchSettings(preview=str(tmp_path / 'previews')))
    summary.bags += run(bags[:2], tmp_path / 'out', engine).bags
    assert summary.ok, summary.summary()
    assert [b.units for b in summary.bags] == [5, 1, 1]
    for bag in bags:
        assert bag_bytes(tmp_path / 'out' / bag.name) == expected[bag.name]
    previews = {p.name: p.read_bytes() for p in (tmp_path / 'previews' / 'long').iterdir()}
    assert len(previews) == 3 * 23 and previews == expected['previews']  # numbered as one
    assert summary.totals()['processed'] == 3 + 5 + 23
    assert not (tmp_path / 'out' / WORK_DIR).exists()
    text = summary.summary()
    assert 'local, 2 workers x 1 thread' in text and '23 sets, 23 processed' in text


def test_corrupt_bag_fails_alone(bags, expected, engine, tmp_path):
    """A truncated bag is reported; the others finish; it leaves no output."""
    broken = tmp_path / 'broken'
    shutil.copytree(bags[2], broken)
    data = (broken / 'long.mcap').read_bytes()
    (broken / 'long.mcap').write_bytes(data[:len(data) // 2])
    summary = run([bags[1], broken, tmp_path / 'missing'], tmp_path / 'out', engine)
    status = {Path(b.input_bag).name: b.status for b in summary.bags}
    assert status == {'missing': BagStatus.FAILED, 'synthetic': BagStatus.DONE,
                      'broken': BagStatus.FAILED}
    assert 'corrupt or truncated' in summary.bags[2].error
    assert bag_bytes(tmp_path / 'out' / 'synthetic') == expected['synthetic']
    assert sorted(p.name for p in (tmp_path / 'out').iterdir()) == ['synthetic']
    assert not summary.ok and 'FAILED' in summary.summary()


def test_resume_after_an_interrupted_run(bags, expected, engine, tmp_path):
    """An interrupt keeps finished bags; --resume verifies them and does the rest."""
    out = tmp_path / 'out'
    finished = []

    def interrupt(line):
        if line.startswith('done'):
            finished.append('long' if '/long:' in line else 'synthetic')
            raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        run([bags[1], bags[2]], out, engine, log=interrupt)
    engine.engine.close()  # as BatchRun closes its own engine: stops the units in flight
    first, = finished
    rest = ({'long', 'synthetic'} - {first}).pop()
    assert bag_bytes(out / first) == expected[first]
    assert not (out / rest).exists()  # what it had done is in parts, not an output
    again = run([bags[1], bags[2]], out, engine)
    status = {Path(b.output_bag).name: b.status for b in again.bags}
    assert status == {first: BagStatus.FAILED, rest: BagStatus.DONE}
    assert 'exists already; --resume' in again.bags[0 if first == 'synthetic' else 1].error
    shutil.rmtree(out / rest)
    resumed = run([bags[1], bags[2]], out, engine, resume=True)
    status = {Path(b.output_bag).name: b.status for b in resumed.bags}
    assert status == {first: BagStatus.COMPLETE, rest: BagStatus.DONE}
    assert resumed.bags[0].report['processed'] == 5
    for name in ('synthetic', 'long'):
        assert bag_bytes(out / name) == expected[name]
    assert not (out / WORK_DIR).exists()
    # a changed input is made again; a record that lies is not trusted
    record = json.loads((out / 'long' / 'dr_stereo_batch.json').read_text())
    record['outputs_written']['/cam/disparity'] = 99
    (out / 'long' / 'dr_stereo_batch.json').write_text(json.dumps(record))
    redone = run([bags[2]], out, engine, resume=True, log=lambda line: None)
    assert redone.bags[0].status is BagStatus.DONE
    assert bag_bytes(out / 'long') == expected['long']


def test_dead_worker_retried_once_then_reported(bags, expected, tmp_path):
    """A unit whose worker dies runs again once; dying twice fails its bag only."""
    marker = tmp_path / 'deaths'
    marker.mkdir()
    other = write_long_bag(tmp_path / 'other', sets=3, size=(40, 56))
    factory = functools.partial(make_dying_stub, deaths=((48, 64, 1), (40, 56, 2)),
                                marker=str(marker))
    summary = BatchRun([str(bags[2]), str(other)], str(tmp_path / 'out'), SETTINGS,
                       chunk_sets=12).run(lambda: LocalEngine(1, SETTINGS, factory))
    long_bag, dying = summary.bags
    assert long_bag.status is BagStatus.DONE and long_bag.retries == 1
    assert bag_bytes(tmp_path / 'out' / 'long') == expected['long']
    assert dying.status is BagStatus.FAILED
    assert 'the worker died 2 times' in dying.error and 'exited with code 7' in dying.error
    assert len(list(marker.iterdir())) == 3


def test_cli_real_weights_two_workers_equal_replay(synthetic_replay, tmp_path, capsys):
    """dr-stereo-batch --workers 2 writes replay's disparities, bit for bit (real weights)."""
    capsys.readouterr()
    code = batch_main([str(BAGS / 'synthetic'), '--output-dir', str(tmp_path / 'out'),
                       '--workers', '2', '--chunk-sets', '1', '--params-file',
                       str(BAGS / 'params' / 'synthetic.yaml'), '--limit', '2', '--json'])
    report = json.loads(capsys.readouterr().out)
    assert code == 0, report
    assert report['counts'] == {'done': 1, 'complete': 0, 'failed': 0}
    bag = report['bags'][0]
    assert (bag['units'], bag['report']['processed']) == (2, 2)
    assert 'dr_stereo_lite.pt' in bag['report']['weights']
    assert bag_bytes(tmp_path / 'out' / 'synthetic') == bag_bytes(synthetic_replay)
