"""
Live replay: ``dr-stereo-replay --live`` feeds a running ``dr_stereo_node`` over DDS.

The node runs in its own process with the bag's parameters file; the player is a
second process; this process subscribes to the outputs and compares them with an
offline replay of the same bag (same weights and settings).
"""

import os
from pathlib import Path
import signal
import subprocess
import sys
import threading
import time

from dr_stereo_ros.inference import BUNDLED_WEIGHTS
from dr_stereo_ros.model import DRStereo, DRStereoConfig
from dr_stereo_ros.model.checkpoint import save_checkpoint
from dr_stereo_ros.processing import load_parameters_file, settings_from_parameters
from dr_stereo_ros.processing.messages import decode_image
from dr_stereo_ros.processing.topics import INPUT_TOPICS
from dr_stereo_ros.replay import replay_bag
from dr_stereo_ros.replay.bag import open_reader, read_messages
from dr_stereo_ros.replay.live import LivePacing, LiveSettings, play_bag, play_messages
from dr_stereo_ros.replay.references import read_output_images, TOLERANCES
from make_sample_bags import SYNTHETIC
import numpy as np
import pytest
import rclpy
from rclpy.executors import SingleThreadedExecutor
from rclpy.qos import QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import CameraInfo, Image
from stereo_msgs.msg import DisparityImage
import torch

ROOT = Path(__file__).resolve().parents[2]
BAGS = ROOT / 'bags'
NAMESPACE = '/stereo'
TIMEOUT = 90.0
INPUTS = tuple(INPUT_TOPICS.values())


class Collector:
    """Subscribe to disparity, uncertainty and depth; keep images by stamp."""

    def __init__(self, node):
        """Create the subscriptions on ``node``."""
        qos = QoSProfile(depth=20, reliability=ReliabilityPolicy.RELIABLE)
        self.cond = threading.Condition()
        self.frames = {'disparity': {}, 'uncertainty': {}, 'depth': {}}
        self.topics = {'disparity': 'disparity', 'uncertainty': 'uncertainty',
                       'depth': 'depth/image_rect'}
        self.subs = [
            node.create_subscription(DisparityImage, f'{NAMESPACE}/disparity',
                                     lambda m: self._store('disparity', m.image), qos),
            node.create_subscription(Image, f'{NAMESPACE}/uncertainty',
                                     lambda m: self._store('uncertainty', m), qos),
            node.create_subscription(Image, f'{NAMESPACE}/depth/image_rect',
                                     lambda m: self._store('depth', m), qos)]

    def _store(self, name, image):
        stamp = image.header.stamp.sec * 1_000_000_000 + image.header.stamp.nanosec
        with self.cond:
            self.frames[name][stamp] = np.array(decode_image(image).pixels, np.float32)
            self.cond.notify_all()

    def wait_for(self, stamps, timeout):
        """Return True once every output arrived for every stamp (False at the deadline)."""
        deadline = time.monotonic() + timeout
        with self.cond:
            while not all(s in f for f in self.frames.values() for s in stamps):
                remaining = deadline - time.monotonic()
                if remaining <= 0:
                    return False
                self.cond.wait(remaining)
            return True


def start(args, env):
    """Start a process whose output is collected in a list by a reader thread."""
    proc = subprocess.Popen(args, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
                            env=env)
    lines = []
    thread = threading.Thread(target=lambda: lines.extend(proc.stdout), daemon=True)
    thread.start()
    return proc, lines


def stop(proc):
    """Interrupt a process, then kill it if it does not exit."""
    if proc.poll() is None:
        proc.send_signal(signal.SIGINT)
        try:
            proc.wait(timeout=15)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()


def test_live_replay_through_the_node_matches_offline_replay(tmp_path):
    """
    Every frame of the synthetic bag, played live at the defaults, equals offline replay.

    The bag's sets are 0.2 s apart, closer than one inference: the player's default
    pacing (each set after the node's output for the one before) loses none.
    """
    params_file = SYNTHETIC.params(BAGS)
    params = load_parameters_file(params_file)
    extra = []
    if not BUNDLED_WEIGHTS.is_file():  # before weights are installed: a fixed random net
        torch.manual_seed(0)
        checkpoint = save_checkpoint(tmp_path / 'random.pt', DRStereo(DRStereoConfig.lite()))
        params['checkpoint'] = str(checkpoint)
        extra = ['-p', f'checkpoint:={checkpoint}']
    config = settings_from_parameters(params)
    offline = replay_bag(SYNTHETIC.path(BAGS), tmp_path / 'offline', config=config)
    expected = read_output_images(tmp_path / 'offline', offline.output_namespace)
    stamps = SYNTHETIC.stamps()

    env = dict(os.environ)
    overrides = []
    for topic in INPUTS:
        prefix = f'qos_overrides.{NAMESPACE}/{topic}.subscription.'
        overrides += ['-p', prefix + 'reliability:=reliable', '-p', prefix + 'depth:=10']
    node_proc, node_log = start(
        [sys.executable, '-m', 'dr_stereo_ros.commands.node', '--ros-args', '-r',
         f'__ns:={NAMESPACE}', '--params-file', str(params_file)] + extra + overrides, env)
    player = None
    context = rclpy.Context()
    rclpy.init(context=context)
    executor = SingleThreadedExecutor(context=context)
    harness = rclpy.create_node('live_replay_harness', context=context)
    collector = Collector(harness)
    executor.add_node(harness)
    spinner = threading.Thread(target=executor.spin, daemon=True)
    spinner.start()
    try:
        deadline = time.monotonic() + TIMEOUT
        while not all(harness.count_publishers(f'{NAMESPACE}/{topic}')
                      for topic in collector.topics.values()):
            assert node_proc.poll() is None, ''.join(node_log)
            assert time.monotonic() < deadline, 'node did not come up:\n' + ''.join(node_log)
            time.sleep(0.05)
        time.sleep(1.0)  # let the node see our subscriptions too (its outputs are lazy)
        player, player_log = start(
            [sys.executable, '-m', 'dr_stereo_ros.commands.replay', '--live',
             str(SYNTHETIC.path(BAGS)), '--namespace', NAMESPACE],
            env)  # at its defaults: it waits for the subscriptions and paces to the node
        assert player.wait(timeout=TIMEOUT) == 0, ''.join(player_log)
        assert 'published 20 messages' in ''.join(player_log), ''.join(player_log)
        assert collector.wait_for(stamps, TIMEOUT), (
            f'got {[sorted(f) for f in collector.frames.values()]}\n' + ''.join(node_log))
    finally:
        if player is not None:
            stop(player)
        stop(node_proc)
        executor.shutdown(timeout_sec=5)
        harness.destroy_node()
        rclpy.try_shutdown(context=context)
    for name, tolerance in TOLERANCES.items():
        for stamp in stamps:
            agreement = tolerance.agreement(collector.frames[name][stamp],
                                            expected[name][stamp])
            assert agreement >= tolerance.min_fraction, (name, stamp, agreement)


def test_live_player_notes_the_transport_and_warns_without_subscribers():
    """Nobody listening: the bounded wait ends in a warning naming every topic."""
    bag = SYNTHETIC.path(BAGS)  # raw images, 5 sets 0.2 s apart
    lines = []
    assert play_bag(bag, LiveSettings(namespace='/nobody_listens', wait_for_subscribers=0.3),
                    log=lines.append) == 20
    assert any(line.startswith('publishing raw images (.../image_rect): the node takes them '
                               f'with its default image_transport:=raw (or --params-file '
                               f'{SYNTHETIC.params(BAGS)})') for line in lines), lines
    warnings = [line for line in lines if line.startswith('warning: no subscriber on')]
    assert len(warnings) == 1, lines
    for topic in INPUTS:
        assert f'/nobody_listens/{topic}' in warnings[0]
    # No node publishes the disparity either: node pacing falls back to the clock, once.
    assert [line for line in lines if line.startswith('warning: nothing publishes')] == [
        "warning: nothing publishes /nobody_listens/disparity: playing by the bag's clock "
        '(is dr_stereo_node running in that namespace?)'], lines

    context = rclpy.Context()
    rclpy.init(context=context)
    executor = SingleThreadedExecutor(context=context)
    listener = rclpy.create_node('live_listener', context=context)
    received = []
    qos = QoSProfile(depth=20, reliability=ReliabilityPolicy.RELIABLE)
    subs = [listener.create_subscription(CameraInfo if 'info' in topic else Image,
                                         f'/listened/{topic}', received.append, qos)
            for topic in INPUTS]
    executor.add_node(listener)
    spinner = threading.Thread(target=executor.spin, daemon=True)
    spinner.start()
    try:
        lines = []
        play_bag(bag, LiveSettings(namespace='/listened', rate=0.3, pace=LivePacing.CLOCK),
                 log=lines.append)
    finally:
        executor.shutdown(timeout_sec=5)
        for sub in subs:
            listener.destroy_subscription(sub)
        listener.destroy_node()
        rclpy.try_shutdown(context=context)
    assert not [line for line in lines if line.startswith('warning')], lines
    assert received


class FakeClock:
    """Monotonic seconds that only move when slept on (or pushed by a test)."""

    def __init__(self):
        """Start at 100 s."""
        self.now = 100.0
        self.sleeps = []

    def __call__(self):
        """Return the current time."""
        return self.now

    def sleep(self, seconds):
        """Advance the clock by ``seconds``."""
        assert seconds > 0
        self.sleeps.append(seconds)
        self.now += seconds


class Recorder:
    """A publisher that records (clock time, topic, payload size)."""

    def __init__(self, topic, clock, sent, work=0.0):
        """Record messages of ``topic`` in ``sent``; each costs ``work`` seconds."""
        self.topic, self.clock, self.sent, self.work = topic, clock, sent, work

    def publish(self, data):
        """Record the message and spend the publishing time."""
        self.sent.append((self.clock(), self.topic, len(data)))
        self.clock.now += self.work


def _stereo_bag_messages():
    reader = open_reader(SYNTHETIC.path(BAGS))
    connections = [c for c in reader.connections if 'image' in c.topic or 'info' in c.topic]
    log_times = [t for _, t, _ in read_messages(reader, connections)]
    return reader, connections, log_times


def _play(settings, stop_after=None, work=0.0, **pacing):
    """Play the synthetic sample bag; ``running`` turns False after ``stop_after`` messages."""
    reader, connections, log_times = _stereo_bag_messages()
    clock, sent = FakeClock(), []
    publishers = {c.topic: Recorder(c.topic, clock, sent, work) for c in connections}
    if 'wait_for_output' in pacing:
        pacing['wait_for_output'] = pacing['wait_for_output'](clock)
    try:
        count = play_messages(reader, connections, publishers, settings,
                              lambda: stop_after is None or len(sent) < stop_after,
                              clock=clock, sleep=clock.sleep, **pacing)
    finally:
        reader.close()
    return count, sent, log_times, clock


@pytest.mark.parametrize('rate', [1.0, 2.5, 0.5])
def test_player_paces_messages_by_log_time_over_rate(rate):
    """Message k goes out (t_k - t_0) / rate after the start, in log-time order."""
    count, sent, log_times, _ = _play(LiveSettings(rate=rate))
    assert count == len(log_times) == 20
    expected = [100.0 + (t - log_times[0]) * 1e-9 / rate for t in log_times]
    np.testing.assert_allclose([s[0] for s in sent], expected, atol=1e-9)
    # 5 sets at 5 Hz (the four messages of a set are logged within 2 ms)
    assert expected[-1] - expected[0] == pytest.approx(0.8 / rate, abs=0.002 / rate)


def test_node_pacing_sends_each_set_after_the_output_of_the_one_before():
    """Each left image after the first waits for the outputs so far; later messages move."""
    calls = []

    def slow_node(clock):
        def wait(sets_sent):
            calls.append((clock(), sets_sent))
            clock.now += 2.0  # the node's inference
            return 2.0
        return wait

    left = '/stereo/left/image_rect'
    count, sent, log_times, _ = _play(LiveSettings(rate=1.0), wait_for_output=slow_node,
                                      set_topic=left)
    assert count == 20
    assert [n for _, n in calls] == [1, 2, 3, 4, 5]  # before sets 2..5, then the last output
    lefts = [t for t, topic, _ in sent if topic == left]
    # 0.2 s apart in the bag, 2 s of inference each: 2.2 s apart, none sent early.
    np.testing.assert_allclose(np.diff(lefts), 2.2, atol=1e-9)
    assert calls[-1][0] >= sent[-1][0]


def test_slow_publishing_catches_up_instead_of_drifting():
    """When publishing takes longer than the spacing, later messages do not wait."""
    count, sent, log_times, clock = _play(LiveSettings(rate=1.0), work=0.5)
    assert count == 20
    # 0.5 s per message, 20 messages in 0.8 s of log time: never ahead, never sleeping.
    assert clock.sleeps == []
    np.testing.assert_allclose([s[0] for s in sent], [100.0 + 0.5 * k for k in range(20)])


def test_loop_starts_again_at_the_first_message_until_stopped():
    """With loop, passes repeat with the same pacing until ``running`` says stop."""
    count, sent, log_times, _ = _play(LiveSettings(rate=2.0, loop=True), stop_after=45)
    assert count == len(sent) == 45
    topics = [s[1] for s in sent]
    assert topics[20:40] == topics[:20] and topics[40:] == topics[:5]
    spacing = np.diff([s[0] for s in sent[:20]])
    np.testing.assert_allclose(np.diff([s[0] for s in sent[20:40]]), spacing, atol=1e-9)
    # The next pass starts at once (its first message is due at its own start).
    assert sent[20][0] == pytest.approx(sent[19][0])


def test_without_loop_one_pass_and_a_stop_request_ends_any_pass_early():
    """No loop: exactly one pass; ``running`` turning False stops mid-pass, loop or not."""
    count, _, _, _ = _play(LiveSettings(loop=False))
    assert count == 20
    for loop in (False, True):
        count, sent, _, _ = _play(LiveSettings(loop=loop), stop_after=7)
        assert count == len(sent) == 7
    count, sent, _, _ = _play(LiveSettings(loop=True), stop_after=0)
    assert count == len(sent) == 0  # stopped before the first message: no error
