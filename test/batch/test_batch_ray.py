"""dr-stereo-batch on Ray (one local cluster for the module): equal to replay, faults."""

import functools
import json
import os
from pathlib import Path

from batch_stubs import bag_bytes, make_dying_stub, make_stub, StubEstimator, write_long_bag
from dr_stereo_ros.batch.ray_engine import RayEngine
from dr_stereo_ros.batch.runner import BatchRun
from dr_stereo_ros.batch.summary import BagStatus
from dr_stereo_ros.batch.work import BatchSettings
from dr_stereo_ros.commands.batch import main as batch_main
from dr_stereo_ros.replay import replay_bag
import pytest

ray = pytest.importorskip('ray')

BAGS = Path(__file__).resolve().parents[2] / 'bags'
TESTS = Path(__file__).resolve().parents[1]  # the shared helpers
SETTINGS = BatchSettings()


@pytest.fixture(scope='module')
def cluster():
    """Start one local 2-CPU cluster for the module; always shut it down."""
    path = os.pathsep.join([str(TESTS.parent), str(TESTS)] + [
        p for p in os.environ.get('PYTHONPATH', '').split(os.pathsep) if p])
    ray.init(address='local', num_cpus=2, include_dashboard=False,
             object_store_memory=80 * 1024 * 1024, log_to_driver=False,
             configure_logging=False, runtime_env={'env_vars': {
                 'PYTHONPATH': path, 'OMP_NUM_THREADS': '1'}})
    try:
        yield
    finally:
        ray.shutdown()


@pytest.fixture(scope='module')
def long_bag(tmp_path_factory):
    """Return a generated 23-set bag."""
    return write_long_bag(tmp_path_factory.mktemp('long') / 'long', sets=23)


def stub_replay(bag, out):
    """Return the messages of a single replay of ``bag`` with the stub."""
    replay_bag(bag, out, estimator=StubEstimator(), warn=lambda m: None)
    return bag_bytes(out)


def test_ray_actors_write_what_replay_writes(cluster, long_bag, tmp_path):
    """Sample bags, a chunked long bag and a corrupt one: replay's bytes, or an error."""
    broken = write_long_bag(tmp_path / 'broken', sets=9, garbage_at=7)  # fails mid-way
    bags = [BAGS / 'motorcycle', BAGS / 'synthetic', long_bag, broken]
    summary = BatchRun([str(b) for b in bags], str(tmp_path / 'out'), SETTINGS,
                       chunk_sets=6).run(lambda: RayEngine(SETTINGS, workers=2,
                                                           estimator_factory=make_stub))
    assert [b.status for b in summary.bags] == [BagStatus.DONE] * 3 + [BagStatus.FAILED]
    assert 'corrupt message on /cam/left/image_rect' in summary.bags[3].error
    assert summary.bags[3].units == 2 and not (tmp_path / 'out' / 'broken').exists()
    assert [b.units for b in summary.bags[:3]] == [1, 1, 4]
    assert summary.engine == 'ray (cluster of this process, 2 CPUs), 2 actors x 1 thread'
    for bag in bags[:3]:
        assert bag_bytes(tmp_path / 'out' / bag.name) == stub_replay(bag, tmp_path / bag.name)
    assert ray.is_initialized()  # an engine leaves a cluster it did not start running


def test_dead_actor_retried_once(cluster, long_bag, tmp_path):
    """An actor that dies is replaced and its unit run again."""
    marker = tmp_path / 'deaths'
    marker.mkdir()
    factory = functools.partial(make_dying_stub, deaths=((48, 64, 1),), marker=str(marker))
    summary = BatchRun([str(long_bag)], str(tmp_path / 'out'), SETTINGS).run(
        lambda: RayEngine(SETTINGS, workers=1, estimator_factory=factory))
    assert summary.ok, summary.summary()
    assert summary.bags[0].retries == 1
    assert bag_bytes(tmp_path / 'out' / 'long') == stub_replay(long_bag, tmp_path / 'r')


def test_cli_ray_real_weights_equal_replay(cluster, synthetic_replay, tmp_path, capsys):
    """dr-stereo-batch --ray writes replay's disparities, bit for bit (real weights)."""
    code = batch_main([str(BAGS / 'synthetic'), '--output-dir', str(tmp_path / 'out'),
                       '--ray', '--chunk-sets', '1', '--params-file',
                       str(BAGS / 'params' / 'synthetic.yaml'), '--limit', '2', '--json'])
    report = json.loads(capsys.readouterr().out)
    assert code == 0, report
    assert report['bags'][0]['units'] == 2
    assert bag_bytes(tmp_path / 'out' / 'synthetic') == bag_bytes(synthetic_replay)
