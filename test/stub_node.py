#!/usr/bin/env python3
"""
Run ``dr_stereo_node`` (its ``main``, with all its defaults) around a stub network.

The stub replaces ``create_estimator`` where the node class looks it up
(:mod:`dr_stereo_ros.ros.node`); ``main`` is the command's
(:mod:`dr_stereo_ros.commands.node`).

The stub returns a constant disparity at once, so a test can push full-size sets
through the node's real topics, sync, worker and publishers without inference.
Arguments are the node's (``--ros-args ...``).
"""

import sys

from dr_stereo_ros.commands import node as node_command
from dr_stereo_ros.inference.estimator import StereoResult
import dr_stereo_ros.ros.node as node_module
import numpy as np

#: The stub's disparity (pixels, before the CameraInfos' cx offset).
STUB_DISPARITY = 20.0


def _stub_estimate(left, right):
    shape = left.shape[:2]
    return StereoResult(np.full(shape, STUB_DISPARITY, np.float32),
                        np.zeros(shape, np.float32), {})


def _create_stub_estimator(*args, **kwargs):
    estimator = _create_estimator(*args, **kwargs)  # the real one: its settings, its log
    estimator.estimate = _stub_estimate
    return estimator


_create_estimator = node_module.create_estimator
node_module.create_estimator = _create_stub_estimator

if __name__ == '__main__':
    sys.exit(node_command.main())
