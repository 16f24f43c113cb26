"""Small stereo bags for the replay tests, and reading bags back."""

from pathlib import Path

from dr_stereo_ros.processing import encode_compressed, MessageClasses
from dr_stereo_ros.replay.bag import BagWriter, jazzy_typestore
import numpy as np
from rosbags.rosbag2 import Reader
from stereo_messages import header, image_msg, motorcycle_infos, textured_pair

BAGS = Path(__file__).resolve().parents[2] / 'bags'
H, W = 48, 64
STAMP0 = 1_000 * 1_000_000_000
PERIOD = 100_000_000
TYPESTORE = jazzy_typestore()
CLASSES = MessageClasses.from_typestore(TYPESTORE)
OUTPUTS = ('disparity', 'uncertainty', 'depth/image_rect', 'depth/camera_info',
           'depth_filtered/image_rect', 'depth_filtered/camera_info')


def write_bag(path, frames=3, storage='mcap', compressed=False, right_size=None,
              skip=(), extra=None, order=None, drop=(), right_offset_ns=0):
    """
    Write a small stereo bag under /cam; return its left-image log times.

    ``right_size`` maps frame index to a (h, w) right image size; ``skip`` names
    inputs to leave out ('right', 'left_info', ...); ``extra`` is (topic, msg);
    ``order`` lists the frame indices to write (default ``range(frames)``; a
    repeated index goes back in time); ``drop`` holds (frame index, input name)
    messages to leave out; ``right_offset_ns`` shifts the right stamps.
    """
    writer = BagWriter(path, storage, TYPESTORE)
    left_px, right_px = textured_pair(H, W)
    suffix = '/compressed' if compressed else ''
    log_times = []
    log_base = STAMP0
    try:
        for n, i in enumerate(range(frames) if order is None else order):
            stamp = STAMP0 + i * PERIOD
            right_stamp = stamp + right_offset_ns
            left_info, _ = motorcycle_infos(CLASSES, H, W, stamp)
            _, right_info = motorcycle_infos(CLASSES, H, W, right_stamp)
            right = right_px
            if right_size and i in right_size:
                right = np.zeros(right_size[i] + (3,), np.uint8)
            msgs = {'left_info': ('/cam/left/camera_info', left_info),
                    'right_info': ('/cam/right/camera_info', right_info),
                    'left': ('/cam/left/image_rect' + suffix, image(left_px, stamp, compressed)),
                    'right': ('/cam/right/image_rect' + suffix,
                              image(right, right_stamp, compressed))}
            log_stamp = log_base + n * PERIOD  # log times always increase
            for k, (name, (topic, msg)) in enumerate(msgs.items()):
                if name not in skip and (i, name) not in drop:
                    writer.write(topic, msg, log_stamp + 1_000_000 * (k + 1))
            log_times.append(log_stamp + 3_000_000)
            if extra is not None:
                writer.write(extra[0], extra[1], log_stamp + 9_000_000)
    finally:
        writer.close()
    return log_times


def image(pixels, stamp, compressed):
    """Return an rgb8 Image (or png CompressedImage) typestore message."""
    if not compressed:
        return image_msg(CLASSES, pixels, 'rgb8', stamp, 'left_optical')
    fmt, data = encode_compressed(pixels, 'rgb8', 'png')
    return TYPESTORE.types['sensor_msgs/msg/CompressedImage'](
        header=header(CLASSES, stamp, 'left_optical'), format=fmt,
        data=np.frombuffer(data, np.uint8).copy())


def bag_messages(path):
    """Return {topic: [(log time, message)]} of a bag (it must open: readable)."""
    out = {}
    with Reader(path) as reader:
        for conn, log_time, data in reader.messages():
            msg = TYPESTORE.deserialize_cdr(data, conn.msgtype)
            out.setdefault(conn.topic, []).append((log_time, msg))
    return out


def stamp_of(msg):
    """Return a message's header stamp in ns."""
    return msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec
