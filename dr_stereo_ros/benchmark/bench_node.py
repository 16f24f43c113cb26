"""Node throughput: pairs at a fixed rate into an in-process ``dr_stereo_node`` (imports rclpy)."""

from __future__ import annotations

from dataclasses import dataclass
import os
import random
import threading
import time
from typing import Any, Dict, List, Optional, Tuple

import rclpy
from rclpy.executors import MultiThreadedExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter
from sensor_msgs.msg import Image
from stereo_msgs.msg import DisparityImage

from .bench_data import bench_image, BenchImage
from .bench_stats import median, percentile
from .bench_variants import Variant
from ..processing import HeaderData, Output
from ..processing.messages import calibration_info_message, image_message
from ..processing.sync import header_stamp_ns, ns_to_stamp
from ..processing.topics import CAMERAS, INPUT_TOPICS
from ..ros.messages import rclpy_message_classes
from ..ros.node import DrStereoNode
from ..ros.sender import reliable_qos, StereoSender

NAMESPACE = 'dr_stereo_bench'
#: Outputs subscribed to: the node computes only outputs that have subscribers.
NODE_OUTPUTS = (Output.DISPARITY.value, Output.DEPTH.value)
DIAGNOSTIC_KEYS = ('latency_ms.mean', 'latency_ms.max', 'processing_ms.mean',
                   'output_rate_hz', 'synced_rate_hz')


@dataclass(frozen=True)
class NodeBenchSettings:
    """
    One node throughput measurement.

    :ivar seconds: how long pairs are published (after a warm-up pair), at ``rate_hz``.
    :ivar variant: precision / iterations / downscale only (as node parameters).
    :ivar checkpoint: the node's ``checkpoint`` ('' = bundled); ``device``: its ``device``.
    :ivar timeout: seconds allowed for discovery, the warm-up pair and the drain.
    :raises ValueError: for non-positive times or a variant the node cannot take.
    """

    seconds: float = 20.0
    rate_hz: float = 10.0
    size: str = 'motorcycle'
    variant: Variant = Variant()
    checkpoint: str = ''
    device: str = 'auto'
    timeout: float = 60.0

    def __post_init__(self) -> None:
        """Reject settings the node cannot take or that measure nothing."""
        if self.seconds <= 0 or self.rate_hz <= 0 or self.timeout <= 0:
            msg = 'seconds, rate_hz and timeout must be > 0'
            raise ValueError(msg)
        variant = self.variant
        if (variant.channels_last is not None or variant.graph_fusion is not None
                or variant.compiled):
            msg = (f'variant {variant.name!r}: the node has no channels_last, graph '
                   'fusion or compile option')
            raise ValueError(msg)


def node_parameters(settings: NodeBenchSettings) -> Dict[str, Any]:
    """Return the node parameter values ``settings`` sets (others keep the defaults)."""
    values: Dict[str, Any] = {'checkpoint': settings.checkpoint, 'device': settings.device}
    variant = settings.variant
    if variant.precision is not None:
        values['precision'] = variant.precision
    if variant.iterations is not None:
        values['iterations'] = variant.iterations
    if variant.downscale is not None:
        values['downscale'] = float(variant.downscale)
    return values


def isolate_ros_traffic() -> Dict[str, str]:
    """Keep DDS traffic local, in a random domain (call before ``rclpy.init``); return the env."""
    values = {'ROS_AUTOMATIC_DISCOVERY_RANGE': 'LOCALHOST',
              'ROS_DOMAIN_ID': str(random.SystemRandom().randint(1, 100))}
    os.environ.update(values)
    return values


def run_node_benchmark(settings: NodeBenchSettings,
                       image: Optional[BenchImage] = None) -> Dict[str, Any]:
    """
    Publish ``image`` (default: ``settings.size``) at ``settings.rate_hz`` into a node.

    :return: JSON-ready rates, latencies and counts; ``error`` is set (the rest may be
        missing) when discovery or the warm-up pair timed out.
    """
    environment = isolate_ros_traffic()
    image = bench_image(settings.size) if image is None else image
    context = rclpy.Context()
    rclpy.init(context=context)
    executor = MultiThreadedExecutor(num_threads=3, context=context)
    nodes: List[Any] = []
    try:
        overrides = [Parameter(k, value=v) for k, v in node_parameters(settings).items()]
        for topic in INPUT_TOPICS.values():
            prefix = f'qos_overrides./{NAMESPACE}/{topic}.subscription.'
            overrides += [Parameter(prefix + 'reliability', value='reliable'),
                          Parameter(prefix + 'depth', value=10)]
        node = DrStereoNode(context=context, namespace=NAMESPACE,
                            parameter_overrides=overrides)
        nodes.append(node)
        harness = _Harness(context, image)
        nodes.append(harness.node)
        for n in nodes:
            executor.add_node(n)
        spinner = threading.Thread(target=executor.spin, daemon=True)
        spinner.start()
        result = _measure(settings, node, harness)
    finally:
        executor.shutdown(timeout_sec=10)
        for n in nodes:
            n.destroy_node()
        rclpy.try_shutdown(context=context)
    result.update({'size': image.name, 'environment': environment,
                   'input_qos': 'reliable, depth 10 (node default: sensor data)'})
    return result


def _measure(settings: NodeBenchSettings, node: Any, harness: '_Harness') -> Dict[str, Any]:
    base = {'seconds': settings.seconds, 'target_rate_hz': settings.rate_hz,
            'estimator': node.processor.estimator.describe()}
    deadline = time.monotonic() + settings.timeout
    while not harness.connected(node):
        if time.monotonic() > deadline:
            return {**base, 'error': f'discovery timed out after {settings.timeout:g} s'}
        time.sleep(0.01)
    warm_stamp = harness.publish()
    if not harness.wait_for(warm_stamp, deadline):
        return {**base, 'error': f'no output for the warm-up pair in {settings.timeout:g} s'}
    counts_before = node.counts
    harness.reset()
    period = 1.0 / settings.rate_hz
    start = time.monotonic()
    published: List[int] = []
    for index in range(max(1, int(round(settings.seconds * settings.rate_hz)))):
        delay = start + index * period - time.monotonic()
        if delay > 0:
            time.sleep(delay)
        published.append(harness.publish())
    window_end = start + len(published) * period
    time.sleep(max(0.0, window_end - time.monotonic()))
    window = time.monotonic() - start
    during = harness.received_count()
    diagnostics = _diagnostic_values(node)
    # Let the pair in flight finish (bounded) so it is not counted as dropped.
    drain = min(settings.timeout, max(5.0, 3.0 * _median_or(harness.latencies_ms(), 0) / 1e3))
    drain_deadline = time.monotonic() + drain
    while not node.idle and time.monotonic() < drain_deadline:
        time.sleep(0.01)
    time.sleep(0.2)
    answered = harness.answered(published)
    latencies = harness.latencies_ms()
    counts = node.counts
    lat_median = median(latencies) if latencies else None
    processing_ms = float(diagnostics.get('processing_ms.mean', 'nan'))
    input_rate = len(published) / window
    return {
        **base,
        'published': len(published), 'answered': answered,
        'unanswered': len(published) - answered,
        'worker_dropped': counts.dropped - counts_before.dropped,
        'input_rate_hz': input_rate,
        'output_rate_hz': during / window,
        # The worker takes the newest pair when it is free: min(input, 1 / processing).
        'expected_rate_hz': min(input_rate, 1e3 / processing_ms) if processing_ms > 0
        else None,
        'stamp_to_receive_ms': {
            'median': lat_median,
            'p90': percentile(latencies, 90.0) if latencies else None,
            'count': len(latencies)},
        'node_diagnostics': diagnostics,
    }


def _median_or(values: List[float], fallback: float) -> float:
    return median(values) if values else fallback


def _diagnostic_values(node: Any) -> Dict[str, str]:
    status = node.diagnostics().status[0]
    return {kv.key: kv.value for kv in status.values if kv.key in DIAGNOSTIC_KEYS}


class _Harness:
    """Publishes the pair with fresh stamps and records the outputs' ages."""

    def __init__(self, context: Any, image: BenchImage) -> None:
        self.node = Node('dr_stereo_bench_harness', namespace=NAMESPACE, context=context)
        self._image = image
        self._classes = rclpy_message_classes()
        qos = reliable_qos(10)
        self.sender = StereoSender(self.node, depth=10)
        self._cond = threading.Condition()
        self._received: Dict[str, Dict[int, float]] = {out: {} for out in NODE_OUTPUTS}
        types = {Output.DISPARITY.value: DisparityImage, Output.DEPTH.value: Image}
        self.subscriptions = [
            self.node.create_subscription(types[out], out,
                                          lambda msg, out=out: self._store(out, msg), qos)
            for out in NODE_OUTPUTS]

    def connected(self, node: Any) -> bool:
        """Return True when every input and output topic is matched."""
        outputs = {out.value: n for out, n in node.output_subscribers().items()}
        return not self.sender.unmatched() and all(outputs.get(out, 0) for out in NODE_OUTPUTS)

    def publish(self) -> int:
        """Publish the pair and both camera infos stamped now; return the stamp (ns)."""
        stamp = self.node.get_clock().now().nanoseconds
        sec, nanosec = ns_to_stamp(stamp)
        infos, images = {}, {}
        for (image_slot, info_slot), side in zip(CAMERAS, ('left', 'right')):
            header = HeaderData(sec, nanosec, f'bench_{side}_optical')
            infos[info_slot] = calibration_info_message(self._classes, self._image.calibration,
                                                        side, header)
            images[image_slot] = image_message(self._classes, header, getattr(self._image, side),
                                               'rgb8')
        self.sender.publish({**infos, **images})
        return stamp

    def _store(self, output: str, msg: Any) -> None:
        now = self.node.get_clock().now().nanoseconds
        stamp = header_stamp_ns(msg)
        with self._cond:
            self._received[output][stamp] = 1e-6 * (now - stamp)
            self._cond.notify_all()

    def wait_for(self, stamp: int, deadline: float) -> bool:
        """Wait until every output of ``stamp`` arrived or ``deadline`` (monotonic)."""
        with self._cond:
            while not all(stamp in self._received[out] for out in NODE_OUTPUTS):
                remaining = deadline - time.monotonic()
                if remaining <= 0:
                    return False
                self._cond.wait(remaining)
        return True

    def reset(self) -> None:
        """Forget what arrived so far."""
        with self._cond:
            for received in self._received.values():
                received.clear()

    def received_count(self) -> int:
        """Return how many pairs have both outputs so far."""
        with self._cond:
            return len(self._complete())

    def answered(self, stamps: List[int]) -> int:
        """Return how many of ``stamps`` got both outputs."""
        with self._cond:
            return len(self._complete() & set(stamps))

    def latencies_ms(self) -> List[float]:
        """Return the age (ms) of each received disparity when it arrived."""
        with self._cond:
            return list(self._received['disparity'].values())

    def _complete(self) -> set:
        sets: Tuple[set, ...] = tuple(set(r) for r in self._received.values())
        return set.intersection(*sets)
