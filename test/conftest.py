"""Test-session setup: isolate ROS 2 traffic of this run from anything else."""

import os
from pathlib import Path
import random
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

    Real weights at the bag's parameters and the default ``--threads`` (1), run
    from a process at 2 threads: replay sets its count and restores the process's
    (the batch tests compare their outputs with it, bit for bit).
    """
    from dr_stereo_ros.inference.threads import torch_threads
    from dr_stereo_ros.replay.cli import main
    import torch

    bags = Path(__file__).resolve().parent.parent / 'bags'
    out = tmp_path_factory.mktemp('synthetic_replay') / 'synthetic'
    with torch_threads(2):
        assert main([str(bags / 'synthetic'), str(out), '--params-file',
                     str(bags / 'params' / 'synthetic.yaml'), '--limit', '2',
                     '--no-progress']) == 0
        assert torch.get_num_threads() == 2
    return out
