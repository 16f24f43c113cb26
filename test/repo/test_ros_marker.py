"""The ``ros`` marker: ``-m "not ros"`` selects the ROS-free tests and imports no rclpy."""

from pathlib import Path
import subprocess
import sys
from types import SimpleNamespace

from conftest import is_ros_test, ros_deselected, TEST_ROOT
import pytest

ROOT = Path(__file__).resolve().parents[2]


def test_the_ros_tests_are_known_by_their_path():
    """test/ros, test/transport and the live replay test are ROS tests; others are not."""
    assert is_ros_test(TEST_ROOT / 'ros' / 'test_node.py')
    assert is_ros_test(TEST_ROOT / 'transport')
    assert is_ros_test(TEST_ROOT / 'replay' / 'test_replay_live.py')
    assert not is_ros_test(TEST_ROOT / 'replay' / 'test_replay_offline.py')
    assert not is_ros_test(TEST_ROOT / 'rosette.py') and not is_ros_test(ROOT / 'setup.py')


@pytest.mark.parametrize('expression, deselected', [
    ('not ros', True), ('not ros and not transport', True), ('', False), ('ros', False),
    ('transport', False), ('not transport', False), ('ros or flake8', False),
])
def test_which_expressions_leave_every_ros_test_out(expression, deselected):
    """Only when no ros-marked test can match is the ROS tree left unimported."""
    config = SimpleNamespace(getoption=lambda name: expression)
    assert ros_deselected(config) is deselected


def test_not_ros_collects_without_rclpy():
    """The conftest hook fails the run if rclpy was imported; the live test is left out."""
    command = [sys.executable, '-m', 'pytest', '--collect-only', '-q', '-p', 'no:cacheprovider',
               '-m', 'not ros', 'test/replay', 'test/benchmark/test_bench.py']
    done = subprocess.run(command, cwd=ROOT, capture_output=True, text=True, timeout=300)
    output = done.stdout + done.stderr
    assert done.returncode == 0, output
    assert 'test/replay/test_replay_topics.py::' in output
    assert 'test_replay_live.py' not in output
    assert 'test_node_settings_map_to_parameters' not in output
    assert 'rclpy was imported' not in output
