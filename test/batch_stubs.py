"""Helpers of the batch tests: a fast stub estimator, dying ones, a long bag."""

import os
from pathlib import Path
from types import SimpleNamespace

from dr_stereo_ros.inference import StereoResult
from dr_stereo_ros.processing import MessageClasses
from dr_stereo_ros.replay.bag import BagWriter, jazzy_typestore
import numpy as np
from stereo_messages import image_msg, motorcycle_infos, textured_pair

TYPESTORE = jazzy_typestore()
CLASSES = MessageClasses.from_typestore(TYPESTORE)
LONG_SIZE = (48, 64)


class StubEstimator:
    """
    A deterministic stand-in for the network: 8-disparity SAD block matching.

    Its outputs depend on every input pixel (so a mixed-up set shows), and it
    runs in milliseconds.
    """

    checkpoint = None

    def __init__(self, deaths=(), marker=None):
        """Die (os._exit) on images of size (h, w) the first n times, for (h, w, n) in deaths."""
        self.config = SimpleNamespace(max_disp=32)
        self.iterations = 1
        self.downscale = 1.0
        self._deaths = {(h, w): n for h, w, n in deaths}
        self._marker = marker

    def estimate(self, left, right):
        """Return the SAD disparity (winner of 0..7) and a cost-based uncertainty."""
        size = tuple(left.shape[:2])
        if size in self._deaths:
            done = list(Path(self._marker).glob(f'death-{size[0]}x{size[1]}-*'))
            if len(done) < self._deaths[size]:
                (Path(self._marker) / f'death-{size[0]}x{size[1]}-{len(done)}').touch()
                os._exit(7)
        lum_l = np.asarray(left, np.float32).reshape(left.shape[0], left.shape[1], -1).mean(-1)
        lum_r = np.asarray(right, np.float32).reshape(right.shape[0], right.shape[1],
                                                      -1).mean(-1)
        costs = np.stack([np.abs(lum_l - np.roll(lum_r, d, axis=1)) for d in range(8)])
        disparity = costs.argmin(0).astype(np.float32) + lum_l / 1024.0
        uncertainty = np.clip(costs.min(0) / 255.0, 0.0, 1.0).astype(np.float32)
        return StereoResult(disparity, uncertainty)


def make_stub(config):
    """Return a :class:`StubEstimator` (an estimator factory of the batch)."""
    return StubEstimator()


def make_dying_stub(config, deaths, marker):
    """Return a stub that dies on some image sizes (see :class:`StubEstimator`)."""
    return StubEstimator(deaths, marker)


def write_long_bag(path, sets=23, storage='mcap', size=LONG_SIZE, garbage_at=None):
    """
    Write a bag of ``sets`` stereo sets under /cam, all textures different.

    ``garbage_at``: the left image of that set is 16 bytes that are no Image.
    """
    height, width = size
    writer = BagWriter(path, storage, TYPESTORE)
    try:
        for i in range(sets):
            stamp = 1_000_000_000_000 + i * 100_000_000
            left, right = textured_pair(height, width, shift=2 + i % 5, seed=i)
            left_info, right_info = motorcycle_infos(CLASSES, height, width, stamp)
            for k, (topic, msg) in enumerate((
                    ('/cam/left/camera_info', left_info),
                    ('/cam/right/camera_info', right_info),
                    ('/cam/left/image_rect', image_msg(CLASSES, left, 'rgb8', stamp)),
                    ('/cam/right/image_rect', image_msg(CLASSES, right, 'rgb8', stamp)))):
                if i == garbage_at and topic == '/cam/left/image_rect':
                    writer.write_raw(topic, msg.__msgtype__, bytes(range(16)), stamp + 3_000_000)
                    continue
                writer.write(topic, msg, stamp + 1_000_000 * (k + 1))
    finally:
        writer.close()
    return Path(path)


def bag_bytes(path):
    """Return {topic: [(log time, CDR bytes)]} of a bag, in the reader's order."""
    from rosbags.rosbag2 import Reader

    out = {}
    with Reader(path) as reader:
        for connection, log_time, data in reader.messages():
            out.setdefault(connection.topic, []).append((log_time, bytes(data)))
    return out
