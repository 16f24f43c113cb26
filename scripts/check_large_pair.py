"""
Send one large stereo set to a dr_stereo_node in another process; report its memory.

Starts ``dr_stereo_node`` at its defaults (plus ``--param``), publishes a textured
rgb8 pair of ``--size`` with both CameraInfos from this process over the bundled
Fast DDS profile, waits for ``disparity`` and ``depth/image_rect`` and prints the
node's peak resident memory (VmHWM) and the internal downscale it reports in
``/diagnostics``. Exit 0 when both outputs came at the input size.

    .venv/bin/python scripts/check_large_pair.py --size 3840x2160
"""

import argparse
import os
import signal
import subprocess
import sys
import threading
import time

import numpy as np


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--size', default='3840x2160', help='WIDTHxHEIGHT')
    parser.add_argument('--param', action='append', default=[],
                        help='extra node parameter NAME:=VALUE')
    parser.add_argument('--timeout', type=float, default=600.0)
    args = parser.parse_args()
    width, height = (int(v) for v in args.size.split('x'))

    from dr_stereo_ros.transport import apply_bundled_profile
    apply_bundled_profile()
    os.environ.setdefault('ROS_DOMAIN_ID', str(40 + os.getpid() % 50))
    os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
    import rclpy
    from rclpy.executors import SingleThreadedExecutor
    from diagnostic_msgs.msg import DiagnosticArray
    from sensor_msgs.msg import CameraInfo, Image
    from stereo_msgs.msg import DisparityImage
    from dr_stereo_ros.processing.topics import CAMERAS
    from dr_stereo_ros.ros.sender import reliable_qos, StereoSender

    namespace = '/large'
    params = sum((['-p', p] for p in args.param), [])
    node = subprocess.Popen([sys.executable, '-m', 'dr_stereo_ros.commands.node', '--ros-args',
                             '-r', f'__ns:={namespace}'] + params, env=dict(os.environ))
    rclpy.init()
    harness = rclpy.create_node('large_pair_sender')
    reliable = reliable_qos(2)
    sender = StereoSender(harness, namespace, depth=2)
    got, diagnostics = {}, {}
    done = threading.Event()

    def store(name):
        def callback(msg):
            image = msg.image if name == 'disparity' else msg
            got[name] = (image.width, image.height)
            if len(got) == 2:
                done.set()
        return callback

    subs = [harness.create_subscription(DisparityImage, f'{namespace}/disparity',
                                        store('disparity'), reliable),
            harness.create_subscription(Image, f'{namespace}/depth/image_rect',
                                        store('depth'), reliable),
            harness.create_subscription(
                DiagnosticArray, '/diagnostics',
                lambda m: diagnostics.update({kv.key: kv.value for kv in m.status[0].values}),
                10)]
    executor = SingleThreadedExecutor()
    executor.add_node(harness)
    spinner = threading.Thread(target=executor.spin, daemon=True)
    spinner.start()
    deadline = time.monotonic() + args.timeout
    while sender.unmatched() or not all(
            harness.count_publishers(f'{namespace}/{t}') for t in ('disparity',
                                                                   'depth/image_rect')):
        if time.monotonic() > deadline or node.poll() is not None:
            print('the node did not come up', file=sys.stderr)
            return 1
        time.sleep(0.1)
    time.sleep(1.0)
    rng = np.random.default_rng(0)
    small = rng.integers(0, 256, (height // 8 + 1, width // 8 + 2, 3), dtype=np.uint8)
    wide = np.repeat(np.repeat(small, 8, 0), 8, 1)[:height]
    left, right = wide[:, 16:width + 16], wide[:, :width]
    stamp = harness.get_clock().now().to_msg()
    infos, images = {}, {}
    for side, pixels, (image_slot, info_slot) in zip(('left', 'right'), (left, right), CAMERAS):
        info = CameraInfo(width=width, height=height)
        info.header.stamp, info.header.frame_id = stamp, f'{side}_optical'
        fx = 0.8 * width
        tx = -fx * 0.1 if side == 'right' else 0.0
        info.k = [fx, 0.0, width / 2, 0.0, fx, height / 2, 0.0, 0.0, 1.0]
        info.p = [fx, 0.0, width / 2, tx, 0.0, fx, height / 2, 0.0, 0.0, 0.0, 1.0, 0.0]
        info.r = [1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0]
        infos[info_slot] = info
        image = Image(width=width, height=height, encoding='rgb8', step=3 * width,
                      data=np.ascontiguousarray(pixels).tobytes())
        image.header.stamp, image.header.frame_id = stamp, f'{side}_optical'
        images[image_slot] = image
    sender.publish(infos)
    time.sleep(35.0)  # the node warms up at the first CameraInfo
    sender.publish(images)
    sent = time.monotonic()
    ok = done.wait(max(1.0, deadline - time.monotonic()))
    took = time.monotonic() - sent
    time.sleep(2.0)
    with open(f'/proc/{node.pid}/status', encoding='ascii') as status:
        hwm = next(line for line in status if line.startswith('VmHWM'))
    node.send_signal(signal.SIGINT)
    node.wait(30)
    print(f'{width}x{height}: outputs {got} {took:.1f} s after the pair; node {hwm.strip()}; '
          f"diagnostics internal_downscale {diagnostics.get('internal_downscale')}, "
          f"memory_budget_mb {diagnostics.get('memory_budget_mb')}, "
          f"sets_downscaled_for_memory {diagnostics.get('sets_downscaled_for_memory')}")
    for sub in subs:
        harness.destroy_subscription(sub)
    executor.shutdown()
    spinner.join(5.0)
    harness.destroy_node()
    rclpy.try_shutdown()
    return 0 if ok and all(size == (width, height) for size in got.values()) else 1


if __name__ == '__main__':
    sys.exit(main())
