#!/usr/bin/env python3
"""
Send full-size stereo sets from a process of its own, as a camera driver does.

Reliable publishers of depth 10 on ``<namespace>/{left,right}/{image_rect,camera_info}``;
it waits for a subscriber on each, sends ``--count`` sets of ``rgb8`` images at
``--rate`` Hz with stamps ``--first-stamp`` + k seconds, then prints ``sent N``.
Its transport is whatever its environment says (``FASTRTPS_DEFAULT_PROFILES_FILE``).
"""

import argparse
import sys
import time

from dr_stereo_ros.processing.sync import Slot
from dr_stereo_ros.ros.messages import rclpy_message_classes
from dr_stereo_ros.ros.sender import StereoSender
import numpy as np
import rclpy
from stereo_messages import image_msg, motorcycle_infos


def main():
    """Send the sets; return 0, or 1 when no subscriber came within ``--wait``."""
    parser = argparse.ArgumentParser(description=__doc__.strip().splitlines()[0])
    parser.add_argument('--namespace', required=True)
    parser.add_argument('--count', type=int, default=20)
    parser.add_argument('--rate', type=float, default=1.0)
    parser.add_argument('--width', type=int, default=741)
    parser.add_argument('--height', type=int, default=500)
    parser.add_argument('--first-stamp', type=int, default=1_000_000_000, help='seconds')
    parser.add_argument('--wait', type=float, default=60.0, help='seconds for subscribers')
    args = parser.parse_args()
    classes = rclpy_message_classes()
    rng = np.random.default_rng(args.first_stamp)
    left = rng.integers(0, 256, (args.height, args.width, 3), dtype=np.uint8)
    right = np.roll(left, -8, axis=1)
    rclpy.init()
    node = rclpy.create_node('stereo_sender')
    sender = StereoSender(node, args.namespace, depth=10)
    if sender.wait_for_subscribers(args.wait):
        print('no subscriber', flush=True)
        return 1
    start = time.monotonic()
    for k in range(args.count):
        stamp = (args.first_stamp + k) * 1_000_000_000
        li, ri = motorcycle_infos(classes, args.height, args.width, stamp)
        sender.publish({
            Slot.LEFT_INFO: li,
            Slot.LEFT_IMAGE: image_msg(classes, left, 'rgb8', stamp, 'left_optical'),
            Slot.RIGHT_INFO: ri,
            Slot.RIGHT_IMAGE: image_msg(classes, right, 'rgb8', stamp, 'right_optical')})
        time.sleep(max(0.0, start + (k + 1) / args.rate - time.monotonic()))
    time.sleep(1.0)  # best-effort readers have no acknowledgements to wait for
    print(f'sent {args.count}', flush=True)
    node.destroy_node()
    rclpy.try_shutdown()
    return 0


if __name__ == '__main__':
    sys.exit(main())
