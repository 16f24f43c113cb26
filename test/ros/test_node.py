"""
The node over real DDS on loopback (isolated domain, see conftest.py).

One node runs in-process with a MultiThreadedExecutor next to a harness node that
publishes inputs and records outputs; every wait is a condition with a deadline.
"""

import itertools
import math
from pathlib import Path
import re
import signal
import subprocess
import sys
import threading
import time

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
import dr_stereo_ros
from dr_stereo_ros.inference import BUNDLED_WEIGHTS
from dr_stereo_ros.inference.devices import cpu_has_fast_bf16
from dr_stereo_ros.processing.errors import PROCESSING_ERROR, Reason
from dr_stereo_ros.processing.messages import decode_image, encode_compressed
from dr_stereo_ros.processing.processor import Output
from dr_stereo_ros.processing.sync import Slot
from dr_stereo_ros.processing.topics import input_topic, INPUT_TOPICS
from dr_stereo_ros.ros.messages import rclpy_message_classes
from dr_stereo_ros.ros.node import DrStereoNode, LatestWorker, OUTPUT_TYPES
from dr_stereo_ros.ros.sender import reliable_qos, StereoSender
import numpy as np
import pytest
import rclpy
from rclpy.exceptions import InvalidParameterValueException
from rclpy.executors import MultiThreadedExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.parameter_client import AsyncParameterClient
from sensor_msgs.msg import CompressedImage
from stereo_messages import (camera_info, image_msg, MOTORCYCLE_B, MOTORCYCLE_DOFFS,
                             MOTORCYCLE_F, motorcycle_infos, textured_pair)

H, W = 48, 64
TIMEOUT = 30.0
CLASSES = rclpy_message_classes()
STAMPS = itertools.count(100)
RELIABLE = reliable_qos(50)
INPUTS = tuple(INPUT_TOPICS.values())


def next_stamp():
    """Return a fresh, increasing stamp in nanoseconds."""
    return next(STAMPS) * 1_000_000_000


def wait_until(predicate, timeout=TIMEOUT, what='condition'):
    """Poll ``predicate`` until it is true or fail at the deadline."""
    deadline = time.monotonic() + timeout
    while not predicate():
        if time.monotonic() > deadline:
            pytest.fail(f'timed out after {timeout} s waiting for {what}')
        time.sleep(0.005)


class Harness(Node):
    """Publish stereo inputs and record every output by stamp."""

    def __init__(self, context, namespace, compressed=False):
        """Create input publishers and output subscriptions in ``namespace``."""
        super().__init__(f'harness_{namespace}', namespace=namespace, context=context)
        self.sender = StereoSender(self, compressed=compressed, depth=50)
        self.cond = threading.Condition()
        self.received = {out: {} for out in Output}
        self.diagnostics = []
        self.subs = [self.create_subscription(OUTPUT_TYPES[out], out.value,
                                              lambda m, out=out: self._store(out, m), RELIABLE)
                     for out in Output]
        self.subs.append(self.create_subscription(DiagnosticArray, '/diagnostics',
                                                  self._store_diagnostics, 10))

    def _store(self, out, msg):
        stamp = msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec
        with self.cond:
            self.received[out][stamp] = msg
            self.cond.notify_all()

    def _store_diagnostics(self, msg):
        with self.cond:
            self.diagnostics.append(msg)
            self.cond.notify_all()

    def wait_for(self, outputs, stamp, timeout=TIMEOUT):
        """Wait until every output in ``outputs`` arrived for ``stamp``; return them."""
        deadline = time.monotonic() + timeout
        with self.cond:
            while not all(stamp in self.received[out] for out in outputs):
                remaining = deadline - time.monotonic()
                if remaining <= 0:
                    have = [out.value for out in outputs if stamp in self.received[out]]
                    pytest.fail(f'timed out waiting for {stamp}: have only {have}')
                self.cond.wait(remaining)
            return {out: self.received[out][stamp] for out in outputs}

    def has(self, out, stamp):
        """Return True when ``out`` arrived for ``stamp``."""
        with self.cond:
            return stamp in self.received[out]

    def publish(self, stamp, left=None, right=None, infos='motorcycle', encoding='rgb8',
                right_stamp=None):
        """Publish one set; ``left``/``right`` default to a good pair, or give messages."""
        right_stamp = stamp if right_stamp is None else right_stamp
        l_px, r_px = textured_pair(H, W, colour=encoding != 'mono8')
        if left is None:
            left = image_msg(CLASSES, l_px, encoding, stamp, 'left_optical')
        if right is None:
            right = image_msg(CLASSES, r_px, encoding, right_stamp, 'right_optical')
        if infos == 'motorcycle':
            li, _ = motorcycle_infos(CLASSES, H, W, stamp)
            _, ri = motorcycle_infos(CLASSES, H, W, right_stamp)
            infos = (li, ri)
        messages = {} if infos is None else {Slot.LEFT_INFO: infos[0], Slot.RIGHT_INFO: infos[1]}
        self.sender.publish({**messages, Slot.LEFT_IMAGE: left, Slot.RIGHT_IMAGE: right})


def reliable_overrides(namespace, topics):
    """Return QoS override parameters making the node's inputs reliable and deeper."""
    overrides = []
    for topic in topics:
        prefix = f'qos_overrides./{namespace}/{topic}.subscription.'
        overrides += [Parameter(prefix + 'reliability', value='reliable'),
                      Parameter(prefix + 'depth', value=20)]
    return overrides


@pytest.fixture(scope='module')
def ros():
    """Start rclpy, the node, the harness and an executor thread; clean up after."""
    context = rclpy.Context()
    rclpy.init(context=context)
    executor = MultiThreadedExecutor(num_threads=4, context=context)
    nodes = []
    try:
        node = DrStereoNode(context=context, namespace='stereo', parameter_overrides=[
            Parameter('device', value='cpu'), Parameter('iterations', value=1),
            Parameter('publish_points', value=True)] + reliable_overrides('stereo', INPUTS))
        nodes.append(node)
        harness = Harness(context, 'stereo')
        nodes.append(harness)
        for n in nodes:
            executor.add_node(n)
        thread = threading.Thread(target=executor.spin, daemon=True)
        thread.start()
        wait_until(lambda: not harness.sender.unmatched()
                   and all(node.output_subscribers().values()),
                   what='discovery')
        yield context, executor, node, harness
    finally:
        executor.shutdown(timeout_sec=10)
        for n in nodes:
            n.destroy_node()
        rclpy.try_shutdown(context=context)


def set_params(node, **values):
    """Set parameters in-process; return the results."""
    return node.set_parameters([Parameter(k, value=v) for k, v in values.items()])


def test_every_output_fields_headers_and_motorcycle_depth(ros):
    """A pair gives all six outputs; depth = f*B/(d - (cx_l - cx_r)) with cx_l != cx_r."""
    _, _, node, harness = ros
    stamp = next_stamp()
    harness.publish(stamp)
    msgs = harness.wait_for(list(Output), stamp)
    for out, msg in msgs.items():
        assert msg.header.frame_id == 'left_optical', out
    disp = msgs[Output.DISPARITY]
    assert disp.image.encoding == '32FC1' and (disp.image.height, disp.image.width) == (H, W)
    assert disp.image.header.stamp == disp.header.stamp
    assert disp.f == pytest.approx(MOTORCYCLE_F) and disp.t == pytest.approx(MOTORCYCLE_B)
    assert disp.min_disparity == pytest.approx(MOTORCYCLE_DOFFS)
    assert disp.max_disparity == pytest.approx(192 + MOTORCYCLE_DOFFS)
    assert disp.delta_d > 0
    roi = disp.valid_window
    assert (roi.x_offset, roi.y_offset, roi.width, roi.height) == (0, 0, W, H)
    d = decode_image(disp.image).pixels
    # The network's raw x_l - x_r on the same pair, computed here with the same weights.
    l_px, r_px = textured_pair(H, W)
    raw = node.processor.estimator.estimate(l_px, r_px).disparity
    np.testing.assert_allclose(d, raw + MOTORCYCLE_DOFFS, rtol=1e-4, atol=1e-3)
    depth = decode_image(msgs[Output.DEPTH]).pixels
    assert msgs[Output.DEPTH].encoding == '32FC1'
    expected = MOTORCYCLE_F * MOTORCYCLE_B / (raw.astype(np.float64) + MOTORCYCLE_DOFFS)
    np.testing.assert_allclose(depth, expected, rtol=1e-4)
    unc = decode_image(msgs[Output.UNCERTAINTY]).pixels
    assert unc.shape == (H, W) and ((unc >= 0) & (unc <= 1)).all()
    info = msgs[Output.DEPTH_INFO]
    assert (info.width, info.height) == (W, H) and info.p[2] == pytest.approx(40.0)
    cloud = msgs[Output.POINTS]
    assert (cloud.height, cloud.width) == (H, W)
    assert [f.name for f in cloud.fields] == ['x', 'y', 'z', 'rgb']


def test_runtime_parameters_gate_and_reach_the_network(ros):
    """uncertainty_threshold, iterations and max_depth apply live; read-only is refused."""
    context, executor, node, harness = ros
    client_node = Node('param_client', context=context)
    executor.add_node(client_node)
    try:
        client = AsyncParameterClient(client_node, '/stereo/dr_stereo_node')
        assert client.wait_for_services(timeout_sec=TIMEOUT)
        future = client.set_parameters([Parameter('gate_mode', value='threshold'),
                                        Parameter('uncertainty_threshold', value=0.0),
                                        Parameter('iterations', value=2)])
        wait_until(future.done, what='parameter service')
        assert all(r.successful for r in future.result().results)
    finally:
        executor.remove_node(client_node)
        client_node.destroy_node()
    stamp = next_stamp()
    harness.publish(stamp)
    msgs = harness.wait_for([Output.DEPTH, Output.DEPTH_FILTERED, Output.UNCERTAINTY], stamp)
    assert node.processor.estimator.iterations == 2
    assert np.isnan(decode_image(msgs[Output.DEPTH_FILTERED]).pixels).all()
    assert np.isfinite(decode_image(msgs[Output.DEPTH]).pixels).all()

    results = set_params(node, uncertainty_threshold=1.0, iterations=1, max_depth=1.0)
    assert all(r.successful for r in results)
    stamp = next_stamp()
    harness.publish(stamp)
    msgs = harness.wait_for([Output.DEPTH, Output.DEPTH_FILTERED], stamp)
    depth = decode_image(msgs[Output.DEPTH]).pixels
    np.testing.assert_array_equal(decode_image(msgs[Output.DEPTH_FILTERED]).pixels, depth)
    assert (depth == np.inf).all()  # Motorcycle f*B / (d + 31) is > 1 m for d < 160
    assert all(r.successful for r in set_params(node, max_depth=0.0))

    # Back to the error-rate gate: it keeps the most certain pixels up to the rate.
    assert all(r.successful for r in set_params(node, gate_mode='error_rate',
                                                max_error_rate=0.2))
    stamp = next_stamp()
    harness.publish(stamp)
    msgs = harness.wait_for([Output.UNCERTAINTY, Output.DEPTH_FILTERED], stamp)
    u = decode_image(msgs[Output.UNCERTAINTY]).pixels
    kept = np.isfinite(decode_image(msgs[Output.DEPTH_FILTERED]).pixels)
    values = {kv.key: kv.value for kv in node.diagnostics().status[0].values}
    assert values['gate_mode'] == 'error_rate' and values['gate.max_error_rate'] == '0.2'
    threshold = float(values['gate.uncertainty_threshold'])
    assert float(values['gate.kept_fraction']) == pytest.approx(np.mean(u <= threshold),
                                                                abs=1e-3)
    assert not kept.any() or u[kept].mean() <= 0.2 + 1e-6
    assert not set_params(node, gate_mode='risk')[0].successful
    assert not set_params(node, max_error_rate=1.5)[0].successful

    assert not set_params(node, checkpoint='/elsewhere.pt')[0].successful
    assert not set_params(node, downscale=2.0)[0].successful
    inverted = [Parameter('min_depth', value=5.0), Parameter('max_depth', value=2.0)]
    assert not node.set_parameters_atomically(inverted).successful
    assert node.processor.settings.max_depth == 0.0
    assert node.processor.settings.min_depth == 0.0


BAD_CASES = {
    'size_mismatch': Reason.SIZE_MISMATCH,
    'encoding_mismatch': Reason.ENCODING_MISMATCH,
    'unknown_encoding': Reason.UNKNOWN_ENCODING,
    'data_size': Reason.DATA_SIZE,
    'empty_image': Reason.EMPTY_IMAGE,
    'non_finite_pixels': Reason.NON_FINITE_PIXELS,
    'fx_zero': Reason.FX_ZERO,
    'zero_baseline': Reason.ZERO_BASELINE,
    'info_size_mismatch': Reason.INFO_SIZE_MISMATCH,
}


def bad_set(case, stamp):
    """Return publish() keyword arguments for a bad set of kind ``case``."""
    l_px, r_px = textured_pair(H, W)
    if case == 'size_mismatch':
        return {'right': image_msg(CLASSES, r_px[:-4], 'rgb8', stamp)}
    if case == 'encoding_mismatch':
        return {'right': image_msg(CLASSES, r_px[..., 0].copy(), 'mono8', stamp)}
    if case == 'unknown_encoding':
        left = image_msg(CLASSES, l_px, 'rgb8', stamp)
        left.encoding = 'yuv422'
        return {'left': left}
    if case == 'data_size':
        return {'left': image_msg(CLASSES, l_px, 'rgb8', stamp, step=3 * W + 2)}
    if case == 'empty_image':
        return {'left': image_msg(CLASSES, l_px[:0], 'rgb8', stamp),
                'right': image_msg(CLASSES, r_px[:0], 'rgb8', stamp)}
    if case == 'non_finite_pixels':
        left, right = (p[..., 1].astype(np.float32) / 255 for p in (l_px, r_px))
        left[5, 7] = np.nan
        return {'left': image_msg(CLASSES, left, '32FC1', stamp, 'left_optical'),
                'right': image_msg(CLASSES, right, '32FC1', stamp)}
    li, ri = motorcycle_infos(CLASSES, H, W, stamp)
    if case == 'fx_zero':
        return {'infos': (camera_info(CLASSES, H, W, fx=0.0, stamp_ns=stamp), ri)}
    if case == 'zero_baseline':
        return {'infos': (li, camera_info(CLASSES, H, W, stamp_ns=stamp))}
    small = motorcycle_infos(CLASSES, H // 2, W // 2, stamp)
    return {'infos': small}


def test_a_pair_over_the_memory_budget_runs_downscaled_at_input_resolution(ros):
    """max_memory_mb below the pair's need: a lower internal resolution, said and counted."""
    from dr_stereo_ros.inference import memory
    _, _, node, harness = ros
    estimator = node.processor.estimator
    half = memory.inference_peak_bytes(H // 2, W // 2, precision=estimator.precision,
                                       disparity_bins=estimator.config.disparity_bins)
    budget_mb = math.ceil(half / memory.MIB)
    try:
        assert all(r.successful for r in set_params(node, max_memory_mb=budget_mb))
        stamp = next_stamp()
        harness.publish(stamp)
        msgs = harness.wait_for([Output.DISPARITY, Output.DEPTH], stamp)
        factor, _ = estimator.network_plan(H, W)
        assert factor < 1.0
        image = msgs[Output.DISPARITY].image
        assert (image.height, image.width) == (H, W)
        # The search range in input pixels grows as the network's resolution falls.
        assert msgs[Output.DISPARITY].max_disparity == pytest.approx(
            192 / factor + MOTORCYCLE_DOFFS)
        values = {kv.key: kv.value for kv in node.diagnostics().status[0].values}
        assert float(values['internal_downscale']) == pytest.approx(factor)
        assert int(values['sets_downscaled_for_memory']) >= 1
        assert values['memory_budget_mb'] == str(budget_mb)
    finally:
        assert all(r.successful for r in set_params(node, max_memory_mb=0))


def test_the_first_camera_info_of_a_size_warms_the_network_up(ros):
    """A CameraInfo alone (no images) prepares the network for its size."""
    _, _, node, harness = ros
    size = (H + 32, W + 32)
    synced = node.counts.sets
    left, right = motorcycle_infos(CLASSES, size[0], size[1], next_stamp())
    harness.sender.publish({Slot.LEFT_INFO: left, Slot.RIGHT_INFO: right})
    wait_until(lambda: size in node.warmed_up_sizes, what='warm-up')
    values = {kv.key: kv.value for kv in node.diagnostics().status[0].values}
    assert values['state'] == 'ready'
    assert node.counts.sets == synced  # infos alone make no set


@pytest.mark.parametrize('case', sorted(BAD_CASES))
def test_bad_input_is_counted_and_the_next_pair_processed(ros, case):
    """Each bad set increments its counter; the following good set is published."""
    _, _, node, harness = ros
    reason = BAD_CASES[case].value
    before = node.bad_input_counts()[reason]
    stamp = next_stamp()
    harness.publish(stamp, **bad_set(case, stamp))
    wait_until(lambda: node.bad_input_counts()[reason] == before + 1, what=reason)
    if case == 'non_finite_pixels':
        msgs = harness.wait_for([Output.DISPARITY, Output.DEPTH], stamp)
        assert np.isnan(decode_image(msgs[Output.DISPARITY].image).pixels[5, 7])
    elif case in ('fx_zero', 'zero_baseline', 'info_size_mismatch'):
        harness.wait_for([Output.UNCERTAINTY], stamp)
    good = next_stamp()
    harness.publish(good)
    harness.wait_for([Output.DISPARITY, Output.DEPTH], good)
    if case in ('fx_zero', 'zero_baseline', 'info_size_mismatch'):
        # Without a usable calibration only the uncertainty was published (checked
        # once the next set's disparity and depth are in: topics are in order).
        assert not harness.has(Output.DISPARITY, stamp)
        assert not harness.has(Output.DEPTH, stamp)


def test_missing_camera_info_and_time_jump(ros):
    """Images without infos give only uncertainty (counted); a backwards stamp resets sync."""
    _, _, node, harness = ros
    missing = Reason.CAMERA_INFO_MISSING.value
    before = node.bad_input_counts()[missing]
    stamp, good = next_stamp(), next_stamp()
    harness.publish(stamp, infos=None)
    li, ri = motorcycle_infos(CLASSES, H, W, good)
    harness.sender.publish({Slot.LEFT_INFO: li, Slot.RIGHT_INFO: ri})
    # Later infos on both topics: those of `stamp` are lost, and its pair goes out.
    harness.wait_for([Output.UNCERTAINTY], stamp)
    assert node.bad_input_counts()[missing] == before + 1
    harness.publish(good, infos=None)  # its infos came first
    harness.wait_for([Output.DISPARITY, Output.DEPTH], good)
    assert not harness.has(Output.DEPTH, stamp)
    assert not harness.has(Output.DISPARITY, stamp)

    jumps = Reason.TIME_JUMP_BACKWARDS.value
    before = node.bad_input_counts()[jumps]
    old = 5_000_000_000  # long before every other stamp: a looping bag
    harness.publish(old)
    harness.wait_for([Output.DISPARITY, Output.DEPTH], old)
    assert node.bad_input_counts()[jumps] >= before + 1
    after = next_stamp()
    harness.publish(after)
    harness.wait_for([Output.DEPTH], after)


def test_approximate_sync_with_offset_stamps(ros):
    """Exact sync drops offset pairs; approximate sync pairs them, header = left."""
    _, _, node, harness = ros
    dropped = node.sync_stats.dropped_images
    stamp = next_stamp()
    harness.publish(stamp, right_stamp=stamp + 3_000_000)
    after = next_stamp()
    harness.publish(after)
    harness.wait_for([Output.DISPARITY], after)
    assert not harness.has(Output.DISPARITY, stamp)
    assert node.sync_stats.dropped_images >= dropped + 2
    results = set_params(node, approximate_sync=True, approximate_sync_tolerance_seconds=0.01)
    assert all(r.successful for r in results)
    try:
        stamp = next_stamp()
        harness.publish(stamp, right_stamp=stamp + 3_000_000)
        msgs = harness.wait_for([Output.DISPARITY, Output.DEPTH], stamp)
        assert msgs[Output.DEPTH].header.frame_id == 'left_optical'
    finally:
        set_params(node, approximate_sync=False)


def test_drops_counted_when_inputs_outpace_inference(ros):
    """A burst is thinned to what the worker can do; the newest set always comes out."""
    _, _, node, harness = ros
    wait_until(lambda: node.idle, what='idle worker')
    counts = node.counts
    stamps = [next_stamp() for _ in range(8)]
    for stamp in stamps:
        harness.publish(stamp)
    harness.wait_for([Output.DISPARITY, Output.DEPTH], stamps[-1])
    wait_until(lambda: node.idle, what='idle worker')
    sets = node.counts.sets - counts.sets
    dropped = node.counts.dropped - counts.dropped
    processed = node.counts.processed - counts.processed
    assert sets == 8 and dropped >= 1 and processed + dropped == 8
    got = [s for s in stamps if harness.has(Output.DISPARITY, s)]
    assert len(got) == processed
    with harness.cond:
        harness.diagnostics.clear()
    with harness.cond:
        harness.cond.wait_for(lambda: harness.diagnostics, timeout=5.0)
        array = harness.diagnostics[-1]
    (status,) = [s for s in array.status if s.name.startswith('/stereo/dr_stereo_node')]
    values = {kv.key: kv.value for kv in status.values}
    assert int(values['sets_dropped']) >= dropped
    # precision 'auto': bf16 on CPUs with bf16 matrix units, fp32 elsewhere
    assert values['device'] == 'cpu'
    assert values['precision'] == ('bf16' if cpu_has_fast_bf16() else 'fp32')
    if BUNDLED_WEIGHTS.is_file():  # the node runs the shipped weights
        assert values['weights'] == str(BUNDLED_WEIGHTS)
        assert 'random weights' not in status.message
    else:
        assert values['weights'] == 'random initialisation'
        assert status.level == DiagnosticStatus.WARN and 'random weights' in status.message
    assert int(values['bad_input.size_mismatch']) == node.bad_input_counts()['size_mismatch']
    for key in ('input_rate_hz.left/image_rect', 'output_rate_hz', 'latency_ms.mean'):
        assert math.isfinite(float(values[key])), key


def test_worker_errors_after_shutdown_are_not_counted():
    """A set that fails because Ctrl-C ended the context is not a processing error."""
    context = rclpy.Context()
    rclpy.init(context=context)
    node = DrStereoNode(context=context, namespace='ending',
                        parameter_overrides=[Parameter('device', value='cpu')])
    try:
        node._on_worker_error(RuntimeError('publish failed'))
        assert node.bad_input_counts()[PROCESSING_ERROR] == 1  # while running: counted
        (status,) = node.diagnostics().status  # every set of the window failed
        assert status.level == DiagnosticStatus.ERROR
        assert status.message.startswith('1 processing errors in 5 s and no set processed')
        rclpy.shutdown(context=context)
        node._on_worker_error(RuntimeError('context is invalid'))
        assert node.bad_input_counts()[PROCESSING_ERROR] == 1
    finally:
        node.destroy_node()
        rclpy.try_shutdown(context=context)


def test_compressed_topics_follow_the_image_remaps(ros):
    """As with image_transport, remapping an image topic moves its /compressed topic."""
    context = ros[0]
    node = DrStereoNode(context=context, namespace='remapped', cli_args=[
        '--ros-args', '-r', 'left/image_rect:=/cam/left/image_rect',
        '-r', 'right/camera_info:=/cam/right/camera_info'], parameter_overrides=[
        Parameter('device', value='cpu'), Parameter('image_transport', value='compressed')])
    try:
        topics = sorted(sub.topic_name for sub in node.subscriptions)
        assert topics == ['/cam/left/image_rect/compressed', '/cam/right/camera_info',
                          '/remapped/left/camera_info',
                          '/remapped/right/image_rect/compressed']
    finally:
        node.destroy_node()
    # Raw topics are remapped once: swapping mislabelled cameras works.
    node = DrStereoNode(context=context, namespace='swapped', cli_args=[
        '--ros-args', '-r', 'left/image_rect:=right/image_rect',
        '-r', 'right/image_rect:=left/image_rect'], parameter_overrides=[
        Parameter('device', value='cpu')])
    try:
        by_slot = {slot: sub.topic_name for slot, sub in node._subscriptions_by_slot.items()}
        assert by_slot[Slot.LEFT_IMAGE] == '/swapped/right/image_rect'
        assert by_slot[Slot.RIGHT_IMAGE] == '/swapped/left/image_rect'
    finally:
        node.destroy_node()


def test_compressed_transport_and_lazy_outputs(ros):
    """With image_transport compressed, png/jpeg pairs work; no subscriber, no work."""
    context, executor, _, _ = ros
    node = DrStereoNode(context=context, namespace='packed', parameter_overrides=[
        Parameter('device', value='cpu'), Parameter('iterations', value=1),
        Parameter('image_transport', value='compressed')] + reliable_overrides(
        'packed', [input_topic(slot, compressed=True) for slot in INPUT_TOPICS]))
    harness = Harness(context, 'packed', compressed=True)
    for sub in harness.subs[:-1]:
        harness.destroy_subscription(sub)
    executor.add_node(node)
    executor.add_node(harness)
    try:
        wait_until(lambda: not harness.sender.unmatched(), what='discovery')
        l_px, r_px = textured_pair(H, W)

        def packed(px, stamp, fmt='png'):
            fmt_string, data = encode_compressed(px, 'rgb8', fmt)
            return CompressedImage(header=CLASSES.header(
                stamp=CLASSES.time(sec=stamp // 10**9, nanosec=0), frame_id='left_optical'),
                format=fmt_string, data=CLASSES.uint8_array(data))

        stamp = next_stamp()
        harness.publish(stamp, left=packed(l_px, stamp), right=packed(r_px, stamp))
        wait_until(lambda: node.counts.sets == 1, what='synced set')
        assert node.counts.no_subscribers == 1 and node.counts.submitted == 0

        sub = harness.create_subscription(
            OUTPUT_TYPES[Output.DEPTH], Output.DEPTH.value,
            lambda m: harness._store(Output.DEPTH, m), RELIABLE)
        wait_until(lambda: node.output_subscribers()[Output.DEPTH], what='depth subscriber')
        bad = next_stamp()
        corrupt = packed(l_px, bad, 'jpeg')
        corrupt.data = CLASSES.uint8_array(b'\xff\xd8 truncated')
        harness.publish(bad, left=corrupt, right=packed(r_px, bad, 'jpeg'))
        wait_until(lambda: node.bad_input_counts()['decode_failed'] == 1, what='decode_failed')
        good = next_stamp()
        harness.publish(good, left=packed(l_px, good, 'jpeg'), right=packed(r_px, good, 'jpeg'))
        (depth,) = harness.wait_for([Output.DEPTH], good).values()
        assert depth.encoding == '32FC1' and (depth.height, depth.width) == (H, W)
        assert node.counts.processed == 1
        assert node.output_subscribers()[Output.DISPARITY] == 0
        harness.destroy_subscription(sub)
    finally:
        executor.remove_node(node)
        executor.remove_node(harness)
        node.destroy_node()
        harness.destroy_node()


def test_console_entry_point_with_params_file(tmp_path):
    """main() starts with --params-file (+ -p), logs its setup and exits 0 on SIGINT."""
    params = tmp_path / 'params.yaml'
    text = (Path(__file__).resolve().parents[2] / 'config' / 'dr_stereo.yaml').read_text()
    params.write_text(text.replace('iterations: 0', 'iterations: 3'))
    proc = subprocess.Popen(
        [sys.executable, '-m', 'dr_stereo_ros.commands.node', '--ros-args', '--params-file',
         str(params), '-p', 'device:=cpu', '-p', 'downscale:=0.5'],
        stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    lines = []
    started = threading.Event()

    def read():
        for line in proc.stdout:
            lines.append(line)
            if 'DR-Stereo' in line:
                started.set()

    reader = threading.Thread(target=read, daemon=True)
    reader.start()
    try:
        assert started.wait(TIMEOUT), ''.join(lines)
        proc.send_signal(signal.SIGINT)
        assert proc.wait(timeout=TIMEOUT) == 0, ''.join(lines)
    finally:
        if proc.poll() is None:
            proc.kill()
    reader.join(5)
    log = ''.join(lines)
    assert '3 GRU updates, downscale 0.5' in log
    assert 'Traceback' not in log
    if BUNDLED_WEIGHTS.is_file():
        assert 'dr_stereo_lite.pt' in log and 'RANDOMLY INITIALISED' not in log
    else:
        assert 'RANDOMLY INITIALISED' in log


def test_unusable_configuration_fails_at_start(ros):
    """A missing checkpoint or an out-of-range value stops the node with a clear error."""
    context = ros[0]
    with pytest.raises(FileNotFoundError, match='does not exist'):
        DrStereoNode(context=context, namespace='broken', parameter_overrides=[
            Parameter('checkpoint', value='/no/such/checkpoint.pt')])
    with pytest.raises(InvalidParameterValueException, match='downscale'):
        DrStereoNode(context=context, namespace='broken2', parameter_overrides=[
            Parameter('downscale', value=3.0)])


def _listed_pair_path():
    """Return the files docs/architecture.md lists under 'One pair through the node'."""
    text = (Path(__file__).resolve().parents[2] / 'docs' / 'architecture.md').read_text()
    section = text.split('## One pair through the node', 1)[1].split('\n## ', 1)[0]
    return re.findall(r'^\d+\. `([\w/]+\.py)`', section, flags=re.MULTILINE)


def test_one_pair_runs_only_the_listed_files(ros):
    """From the subscription callback to publishing, a pair runs only the listed files."""
    listed = _listed_pair_path()
    package = Path(dr_stereo_ros.__file__).resolve().parent
    assert 0 < len(listed) <= 10 and all((package / name).is_file() for name in listed)
    ran, recording = set(), threading.Event()

    def profile(frame, event, arg):
        if event == 'call' and recording.is_set():
            ran.add(frame.f_code.co_filename)

    threading.setprofile(profile)  # the node's worker thread inherits it
    try:
        node = DrStereoNode(context=ros[0], namespace='traced', parameter_overrides=[
            Parameter('device', value='cpu'), Parameter('precision', value='fp32'),
            Parameter('iterations', value=1), Parameter('publish_points', value=True)])
    finally:
        threading.setprofile(None)
    harness = Harness(ros[0], 'traced')
    try:
        wait_until(lambda: all(node.output_subscribers().values()), what='discovery')
        for traced in (False, True):  # the first set also warms the network up
            stamp = next_stamp()
            l_px, r_px = textured_pair(H, W)
            infos = motorcycle_infos(CLASSES, H, W, stamp)
            images = [image_msg(CLASSES, px, 'rgb8', stamp, frame)
                      for px, frame in ((l_px, 'left_optical'), (r_px, 'right_optical'))]
            if traced:
                recording.set()
                sys.setprofile(profile)
            try:
                for slot, msg in zip((Slot.LEFT_INFO, Slot.RIGHT_INFO, Slot.LEFT_IMAGE,
                                      Slot.RIGHT_IMAGE), (*infos, *images)):
                    node._on_message(slot, msg)
                wait_until(lambda: node.idle, what='the set')
            finally:
                sys.setprofile(None)
                recording.clear()
        assert node.counts.processed == 2
    finally:
        node.destroy_node()
        harness.destroy_node()
    files = {Path(name).resolve() for name in ran}
    used = {p.relative_to(package).as_posix() for p in files if package in p.parents}
    used = {name for name in used if not name.startswith('model/')}
    assert used <= set(listed), f'not in docs/architecture.md: {sorted(used - set(listed))}'
    assert set(listed) <= used, f'listed but not run: {sorted(set(listed) - used)}'


# --- the newest-item-wins worker thread ----------------------------------------
def test_newest_item_wins_and_drops_are_returned():
    """While busy, waiting items are replaced (and handed back); the newest runs."""
    gate = threading.Event()
    started = threading.Event()
    seen = []

    def handler(item):
        seen.append(item)
        started.set()
        gate.wait(5)

    worker = LatestWorker(handler, on_error=lambda exc: None)
    try:
        assert worker.submit(0) is None
        assert started.wait(5)
        assert worker.submit(1) is None
        assert worker.submit(2) == 1
        assert worker.submit(3) == 2
        assert not worker.idle
        gate.set()
        done = threading.Event()
        worker.submit(4)  # replaces 3 or runs after it
        while not done.wait(0.01):
            if worker.idle:
                done.set()
        assert seen[0] == 0 and seen[-1] == 4 and 1 not in seen and 2 not in seen
        assert worker.processed == len(seen)
    finally:
        worker.stop()


def test_errors_do_not_kill_the_thread():
    """A raising handler reports to on_error and the next item still runs."""
    errors, seen = [], []
    done = threading.Event()

    def handler(item):
        if item == 'bad':
            raise RuntimeError('boom')
        seen.append(item)
        done.set()

    worker = LatestWorker(handler, on_error=errors.append)
    try:
        worker.submit('bad')
        while not worker.idle:
            threading.Event().wait(0.01)
        worker.submit('good')
        assert done.wait(5)
        assert seen == ['good'] and [str(e) for e in errors] == ['boom']
    finally:
        worker.stop()


def test_stop_says_whether_the_thread_ended():
    """stop() joins an idle worker; a handler still busy after the timeout is reported."""
    assert LatestWorker(lambda item: None, on_error=lambda exc: None).stop(5) is True
    gate, started = threading.Event(), threading.Event()

    def handler(item):
        started.set()
        gate.wait(5)

    worker = LatestWorker(handler, on_error=lambda exc: None)
    worker.submit('slow')
    assert started.wait(5)
    assert worker.stop(0.05) is False
    gate.set()
    assert worker.stop(5) is True
