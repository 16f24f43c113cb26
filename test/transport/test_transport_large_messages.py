"""
Full-size images between processes at default QoS (the ``transport`` marker).

The node runs its own ``main`` with every default (QoS included) around a stub
network (``stub_node.py``); the sender is a process of its own
(``stereo_sender.py``, like a camera driver, or ``dr-stereo-replay --live``);
this process is the best-effort subscriber of the outputs and reads the
node's counters from ``/diagnostics``. Sets go at 2 Hz rather than the 1 Hz of
a slow camera: the loss being tested is of samples too big for the sender's
shared memory, which does not depend on the rate, and the stub keeps up at
either. Every wait is a condition with a deadline.
"""

import os
from pathlib import Path
import subprocess
import sys
import threading
import time

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from dr_stereo_ros.processing import StereoCalibration
from dr_stereo_ros.processing.health import TRANSPORT_DOCS
from dr_stereo_ros.transport import bundled_profile
from make_sample_bags import SampleBag, write_stereo_bag
import numpy as np
import pytest
import rclpy
from rclpy.executors import SingleThreadedExecutor
from rclpy.qos import qos_profile_sensor_data, QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import Image
from stereo_msgs.msg import DisparityImage

pytestmark = pytest.mark.transport

HERE = Path(__file__).resolve().parents[1]  # the shared helpers
NAMESPACE = '/large'
COUNT, RATE = 20, 2.0
HEIGHT, WIDTH = 500, 741  # the Motorcycle pair's size: 1.1 MB rgb8, 1.5 MB 32FC1
#: The unconfigured sender's size (a 1.5 MP camera, 4.4 MB rgb8). At the Motorcycle's
#: size Fast DDS's defaults lose most images, but now and then enough of them get
#: through that the node rightly sees no loss. A sample four times as large has four
#: times the fragments that must all fit the default 208 KiB socket buffer.
LOSSY_HEIGHT, LOSSY_WIDTH = 2 * HEIGHT, 2 * WIDTH
TIMEOUT = 120.0
#: What a user could have set; removed so that each process starts unconfigured.
USER_TRANSPORT = ('FASTRTPS_DEFAULT_PROFILES_FILE', 'FASTDDS_DEFAULT_PROFILES_FILE',
                  'FASTDDS_BUILTIN_TRANSPORTS', 'SKIP_DEFAULT_XML_FILE')
LOST_IN_TRANSPORT = 'large messages are probably lost in transport'


def environment(**extra):
    """Return this process's environment without transport settings, plus ``extra``."""
    env = {k: v for k, v in os.environ.items() if k not in USER_TRANSPORT}
    env.update(OMP_NUM_THREADS='1', PYTHONUNBUFFERED='1', **extra)
    return env


def run(args, env, timeout=TIMEOUT):
    """Run a process to its end; return its output (fail with it on a non-zero exit)."""
    done = subprocess.run(args, env=env, capture_output=True, text=True, timeout=timeout)
    output = done.stdout + done.stderr
    assert done.returncode == 0, output
    return output


def stamp_ns(msg):
    """Return a header's stamp in nanoseconds."""
    return msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec


class Observer:
    """Best-effort subscriber of disparity and depth; collects /diagnostics."""

    def __init__(self, node):
        """Subscribe on ``node``."""
        self.cond = threading.Condition()
        self.stamps = {'disparity': set(), 'depth/image_rect': set()}
        self.diagnostics = []  # (receipt time, DiagnosticStatus)
        self.subs = [
            node.create_subscription(DisparityImage, f'{NAMESPACE}/disparity',
                                     lambda m: self._output('disparity', m),
                                     qos_profile_sensor_data),
            node.create_subscription(Image, f'{NAMESPACE}/depth/image_rect',
                                     lambda m: self._output('depth/image_rect', m),
                                     qos_profile_sensor_data),
            node.create_subscription(DiagnosticArray, '/diagnostics', self._diagnostics,
                                     QoSProfile(depth=10,
                                                reliability=ReliabilityPolicy.RELIABLE))]

    def _output(self, name, msg):
        with self.cond:
            self.stamps[name].add(stamp_ns(msg))

    def _diagnostics(self, msg):
        now = time.monotonic()
        with self.cond:
            for status in msg.status:
                if status.name.startswith(f'{NAMESPACE}/dr_stereo_node'):
                    self.diagnostics.append((now, status))
                    self.cond.notify_all()

    def wait(self, predicate, what, timeout=TIMEOUT):
        """Wait until ``predicate()`` (called under the lock) holds; return its value."""
        with self.cond:
            value = self.cond.wait_for(predicate, timeout)
        assert value, f'timed out after {timeout} s waiting for {what}'
        return value

    def settled(self, after):
        """
        Return the counters once they stopped changing, from diagnostics after ``after``.

        Two consecutive reports (1 s apart) with the same synced and processed
        counts: the node has handled everything that reached it.
        """
        def stable():
            later = [values(s) for t, s in self.diagnostics if t > after]
            keys = ('sets_synced', 'sets_processed')
            if len(later) >= 2 and all(later[-1][k] == later[-2][k] for k in keys):
                return later[-1]
            return None
        return self.wait(stable, 'settled counters')

    def latest(self):
        """Return the latest diagnostics' counters."""
        with self.cond:
            return values(self.diagnostics[-1][1])

    def received(self, stamps):
        """Return how many of ``stamps`` each output delivered."""
        with self.cond:
            return {name: len(got & set(stamps)) for name, got in self.stamps.items()}

    def statuses(self, after):
        """Return the statuses received after ``after``."""
        with self.cond:
            return self.statuses_unlocked(after)

    def statuses_unlocked(self, after):
        """Return the statuses received after ``after`` (the caller holds the lock)."""
        return [s for t, s in self.diagnostics if t > after]


def values(status):
    """Return a status's counters as integers (other values as strings)."""
    out = {}
    for kv in status.values:
        out[kv.key] = int(kv.value) if kv.value.isdigit() else kv.value
    return out


@pytest.fixture(scope='module')
def ros():
    """Start the stub node (all defaults) and this process's observer; clean up after."""
    node_proc = subprocess.Popen(
        [sys.executable, str(HERE / 'stub_node.py'), '--ros-args', '-r', f'__ns:={NAMESPACE}'],
        env=environment(), stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    node_log = []
    reader = threading.Thread(target=lambda: node_log.extend(node_proc.stdout), daemon=True)
    reader.start()
    context = rclpy.Context()
    rclpy.init(context=context)
    executor = SingleThreadedExecutor(context=context)
    harness = rclpy.create_node('large_messages_observer', context=context)
    observer = Observer(harness)
    executor.add_node(harness)
    spinner = threading.Thread(target=executor.spin, daemon=True)
    spinner.start()
    try:
        deadline = time.monotonic() + TIMEOUT
        while not (all(s.get_publisher_count() for s in observer.subs) and observer.diagnostics):
            assert node_proc.poll() is None, ''.join(node_log)
            assert time.monotonic() < deadline, 'node did not come up:\n' + ''.join(node_log)
            time.sleep(0.05)
        time.sleep(1.0)  # the node sees our subscriptions too (its outputs are lazy)
        yield observer, node_log
    finally:
        if node_proc.poll() is None:
            node_proc.terminate()
            try:
                node_proc.wait(timeout=15)
            except subprocess.TimeoutExpired:
                node_proc.kill()
                node_proc.wait()
        executor.shutdown(timeout_sec=5)
        harness.destroy_node()
        rclpy.try_shutdown(context=context)


def account(observer, before, started, stamps, label):
    """Return (synced, processed, received per output) of one run; print them."""
    after = observer.settled(time.monotonic())
    synced = after['sets_synced'] - before['sets_synced']
    processed = after['sets_processed'] - before['sets_processed']
    others = sum(after[k] - before[k] for k in ('sets_dropped', 'sets_rejected',
                                                'sets_without_subscribers'))
    received = observer.received(stamps)
    with observer.cond:
        missing = sorted(stamps.index(s) for s in set(stamps) - observer.stamps['disparity'])
    print(f'{label}: {synced}/{len(stamps)} pairs synced, {processed} processed '
          f'({others} dropped/rejected/unsubscribed), best-effort subscriber got {received}; '
          f'frames without disparity: {missing}')
    assert synced >= 0.95 * len(stamps), (synced, after)
    assert processed + others == synced and processed >= len(stamps) // 2, after
    for name, got in received.items():
        assert got >= 0.95 * processed, (name, got, processed)
    lost = [s.message for s in observer.statuses(started) if LOST_IN_TRANSPORT in s.message]
    assert not lost, lost
    return synced, processed, received


def test_a_configured_driver_gets_full_size_pairs_through_the_node(ros):
    """A sender with the documented profile: >= 95 % synced, >= 95 % of outputs arrive."""
    observer, node_log = ros
    assert any('transport: bundled Fast DDS profile (128 MB shared memory + UDPv4)' in line
               for line in node_log), ''.join(node_log)
    before, started = observer.latest(), time.monotonic()
    assert before['transport'].startswith('bundled Fast DDS profile')  # also in /diagnostics
    first = 1_000_000_000
    output = run([sys.executable, str(HERE / 'stereo_sender.py'), '--namespace', NAMESPACE,
                  '--count', str(COUNT), '--rate', str(RATE), '--first-stamp', str(first),
                  '--width', str(WIDTH), '--height', str(HEIGHT)],
                 environment(FASTRTPS_DEFAULT_PROFILES_FILE=str(bundled_profile())))
    assert f'sent {COUNT}' in output, output
    stamps = [(first + k) * 1_000_000_000 for k in range(COUNT)]
    account(observer, before, started, stamps, 'configured sender')


def test_b_an_unconfigured_driver_makes_diagnostics_name_the_transport(ros):
    """Fast DDS defaults on the sender: infos arrive, images do not, and /diagnostics says why."""
    observer, _ = ros
    before, started = observer.latest(), time.monotonic()
    output = run([sys.executable, str(HERE / 'stereo_sender.py'), '--namespace', NAMESPACE,
                  '--count', str(COUNT), '--rate', str(RATE), '--first-stamp',
                  str(1_000_000_100), '--width', str(LOSSY_WIDTH), '--height',
                  str(LOSSY_HEIGHT)], environment())
    assert f'sent {COUNT}' in output, output

    def warned():
        return [s for t, s in observer.diagnostics
                if t > started and LOST_IN_TRANSPORT in s.message] or None
    with observer.cond:
        observer.cond.wait_for(warned, 10.0)
        found, seen = warned(), [s.message for s in observer.statuses_unlocked(started)]
    assert found, f'no transport warning in the diagnostics since the sender started: {seen}'
    status = found[0]
    assert status.level == DiagnosticStatus.WARN
    assert TRANSPORT_DOCS in status.message
    # A camera whose images are lost is not called silent (no hunt for a wiring mistake).
    # (The other camera's CameraInfo, sent after a large image, may be lost as well.)
    lost = status.message.partition('images lost: ')[2].partition('; large messages')[0]
    named = [t for t in ('left/image_rect', 'right/image_rect') if f'on {t} for' in lost]
    assert named, status.message
    silent = status.message.partition('no messages on ')[2]
    assert not [t for t in named if t in silent], status.message
    synced = observer.latest()['sets_synced'] - before['sets_synced']
    print(f'unconfigured sender: {synced}/{COUNT} pairs synced; {status.message}')
    # The verdict is about the last 5 s: it clears once the sender has stopped.
    stopped = time.monotonic()
    observer.wait(lambda: [s for t, s in observer.diagnostics
                           if t > stopped and LOST_IN_TRANSPORT not in s.message],
                  'the warning to clear', timeout=15.0)


def test_c_live_replay_of_a_full_size_raw_bag_reaches_the_node(ros, tmp_path):
    """dr-stereo-replay --live at its defaults sends full-size raw sets as (a) does."""
    observer, _ = ros
    sample = SampleBag('large', 'mcap', COUNT, False, (), 1)
    calibration = StereoCalibration(fx=995.0, fy=995.0, cx_left=370.0, cx_right=401.0,
                                    cy=249.5, baseline=0.193, width=WIDTH, height=HEIGHT)
    rng = np.random.default_rng(0)
    left = rng.integers(0, 256, (HEIGHT, WIDTH, 3), dtype=np.uint8)
    bag = write_stereo_bag(tmp_path / 'large', sample, calibration,
                           [(left, np.roll(left, -8, axis=1))] * COUNT)
    before, started = observer.latest(), time.monotonic()
    # Recorded at 5 Hz: rate 0.4 plays 2 Hz.
    output = run([sys.executable, '-m', 'dr_stereo_ros.commands.replay', '--live', str(bag),
                  '--namespace', NAMESPACE, '--rate', str(RATE / 5.0),
                  '--wait-for-subscribers', '60'], environment())
    assert 'transport: bundled Fast DDS profile' in output, output
    assert f'published {4 * COUNT} messages' in output, output
    account(observer, before, started, sample.stamps(), 'live replay')
