"""Test-session setup: isolate ROS 2 traffic of this run from anything else."""

import itertools
import os
from pathlib import Path
import random
import re
import sys

import pytest

# The shared helpers (stereo_messages, stub_node, ...) live here; the tests in the
# subfolders import them by name.
sys.path.insert(0, str(Path(__file__).resolve().parent))

# A random domain and localhost-only discovery keep parallel runs (and other
# machines) from seeing each other's topics. Set before rclpy is imported anywhere.
os.environ.setdefault('ROS_DOMAIN_ID', str(random.randint(1, 100)))
os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
os.environ.setdefault('RMW_IMPLEMENTATION', 'rmw_fastrtps_cpp')


TEST_ROOT = Path(__file__).resolve().parent
#: The tests that need rclpy or ROS message packages (folders and files under test/).
#: They get the ``ros`` marker, and with ``-m "not ros"`` they are not even imported,
#: so that run works without a ROS middleware.
ROS_TESTS = ('ros', 'transport', 'replay/test_replay_live.py')


def is_ros_test(path) -> bool:
    """Return True for a path in (or under) one of :data:`ROS_TESTS`."""
    try:
        relative = Path(path).resolve().relative_to(TEST_ROOT)
    except ValueError:
        return False
    return any(relative == Path(p) or Path(p) in relative.parents for p in ROS_TESTS)


def ros_deselected(config) -> bool:
    """Return True when the ``-m`` expression selects no test marked ``ros``."""
    expression = config.getoption('markexpr') or ''
    if not expression:
        return False
    from _pytest.mark.expression import Expression

    compiled = Expression.compile(expression)
    others = sorted(set(re.findall(r'[A-Za-z_]\w*', expression)) - {'and', 'or', 'not', 'ros'})
    for values in itertools.product((False, True), repeat=len(others)):
        marks = dict(zip(others, values), ros=True)
        if compiled.evaluate(lambda name: marks.get(name, False)):
            return False
    return True


def pytest_ignore_collect(collection_path, config):
    """Do not import the ROS tests when ``-m`` deselects them."""
    if is_ros_test(collection_path) and ros_deselected(config):
        return True
    return None


@pytest.hookimpl(tryfirst=True)
def pytest_collection_modifyitems(config, items):
    """Mark every test of :data:`ROS_TESTS` ``ros`` (before ``-m`` selects)."""
    for item in items:
        if is_ros_test(item.path):
            item.add_marker(pytest.mark.ros)


def pytest_sessionfinish(session, exitstatus):
    """Fail a ``-m "not ros"`` run in which rclpy was imported after all."""
    if ros_deselected(session.config) and 'rclpy' in sys.modules:
        session.exitstatus = pytest.ExitCode.TESTS_FAILED
        reporter = session.config.pluginmanager.get_plugin('terminalreporter')
        if reporter is not None:
            reporter.write_line('rclpy was imported although -m deselects the ros tests: '
                                'mark the test that needs it ros (or add it to ROS_TESTS '
                                'in test/conftest.py)', red=True)


def pytest_configure(config):
    """Register the markers used by the ament linters."""
    for marker in ('flake8', 'linter', 'pep257'):
        config.addinivalue_line('markers', f'{marker}: ament linter test')
    config.addinivalue_line('markers', 'transport: full-size images between processes over '
                            'DDS at default QoS (about a minute; -m "not transport" skips)')


@pytest.fixture(scope='session')
def synthetic_replay(tmp_path_factory):
    """
    Return a ``dr-stereo-replay`` output of the first 2 sets of bags/synthetic.

    Real weights at the bag's parameters and ``--threads 1`` (batch's default per
    worker), run from a process at 2 threads: replay sets its count and restores the
    process's (the batch tests compare their outputs with it, bit for bit).
    """
    from dr_stereo_ros.inference.threads import torch_threads
    from dr_stereo_ros.commands.replay import main
    import torch

    bags = Path(__file__).resolve().parent.parent / 'bags'
    out = tmp_path_factory.mktemp('synthetic_replay') / 'synthetic'
    with torch_threads(2):
        assert main([str(bags / 'synthetic'), str(out), '--params-file',
                     str(bags / 'params' / 'synthetic.yaml'), '--limit', '2',
                     '--threads', '1', '--no-progress']) == 0
        assert torch.get_num_threads() == 2
    return out
