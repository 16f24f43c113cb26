"""Test-session setup: isolate ROS 2 traffic of this run from anything else."""

import os
import random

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
