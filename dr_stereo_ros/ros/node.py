"""``dr_stereo_node``: the ROS 2 stereo depth node over the processing core, and its worker."""

from __future__ import annotations

import copy
import dataclasses
import math
import os
import threading
import time
from typing import Any, Callable, Dict, FrozenSet, List, Optional

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rcl_interfaces.msg import (FloatingPointRange, IntegerRange, ParameterDescriptor,
                                SetParametersResult)
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import qos_profile_sensor_data, QoSProfile, ReliabilityPolicy
from rclpy.qos_overriding_options import QoSOverridingOptions
from sensor_msgs.msg import CameraInfo, CompressedImage, Image, PointCloud2
from stereo_msgs.msg import DisparityImage

from .messages import rclpy_message_classes
from ..processing import (create_estimator, Output, PARAMETERS, ParameterSpec, Reason,
                          settings_from_parameters, Slot, StereoProcessor,
                          StereoSynchronizer, SyncedSet, SyncStats)
from ..processing.health import assess, Level
from ..processing.parameters import NODE_NAME
from ..processing.pipeline import (LogLine, PipelineStats, SetCounts, SetPipeline,
                                   STATS_WINDOW_SECONDS)
from ..processing.topics import COMPRESSED_SUFFIX, DIAGNOSTICS_TOPIC, IMAGE_SLOTS, INPUT_TOPICS
from ..transport import transport_in_force, TransportSettings

OUTPUT_TYPES = {
    Output.DISPARITY: DisparityImage, Output.UNCERTAINTY: Image, Output.DEPTH: Image,
    Output.DEPTH_INFO: CameraInfo, Output.DEPTH_FILTERED: Image,
    Output.DEPTH_FILTERED_INFO: CameraInfo, Output.POINTS: PointCloud2,
}
_DIAGNOSTIC_LEVELS = {Level.OK: DiagnosticStatus.OK, Level.WARN: DiagnosticStatus.WARN,
                      Level.ERROR: DiagnosticStatus.ERROR}
#: How long destroy_node waits for the estimate in progress.
WORKER_STOP_SECONDS = 10.0
_NOTHING = object()


class LatestWorker:
    """
    Run ``handler(item)`` on a thread named ``name``, newest item first, no queue.

    Exceptions from ``handler`` go to ``on_error``; the thread keeps running.
    """

    def __init__(self, handler: Callable[[Any], None], *,
                 on_error: Callable[[Exception], None], name: str = 'latest_worker') -> None:
        """Start the thread."""
        self._handler = handler
        self._on_error = on_error
        self._cond = threading.Condition()
        self._pending: Any = _NOTHING
        self._busy = False
        self._stopping = False
        self.processed = 0
        self._thread = threading.Thread(target=self._run, name=name, daemon=True)
        self._thread.start()

    def submit(self, item: Any) -> Optional[Any]:
        """Hand over ``item`` without blocking; return the waiting item it replaced, or None."""
        with self._cond:
            replaced = None if self._pending is _NOTHING else self._pending
            self._pending = item
            self._cond.notify()
        return replaced

    @property
    def idle(self) -> bool:
        """Return True when nothing is waiting or running."""
        with self._cond:
            return self._pending is _NOTHING and not self._busy

    def stop(self, timeout: float = 10.0) -> bool:
        """Stop after the current item and join; return False if it still ran at ``timeout``."""
        with self._cond:
            self._stopping = True
            self._pending = _NOTHING
            self._cond.notify()
        self._thread.join(timeout)
        return not self._thread.is_alive()

    def _run(self) -> None:
        while True:
            with self._cond:
                while self._pending is _NOTHING and not self._stopping:
                    self._cond.wait()
                if self._stopping:
                    return
                item, self._pending = self._pending, _NOTHING
                self._busy = True
            try:
                self._handler(item)
            except Exception as exc:  # the worker must survive anything a set does
                self._on_error(exc)
            finally:
                with self._cond:
                    self._busy = False
                    self.processed += 1


@dataclasses.dataclass(frozen=True)
class _WarmUp:
    """A worker job: prepare the network for one image size (height, width)."""

    height: int
    width: int


def _descriptor(spec: ParameterSpec) -> ParameterDescriptor:
    descriptor = ParameterDescriptor(name=spec.name, description=spec.description,
                                     read_only=spec.read_only)
    if spec.choices:
        descriptor.additional_constraints = 'one of: ' + ', '.join(spec.choices)
    if isinstance(spec.default, float):
        descriptor.floating_point_range = [FloatingPointRange(
            from_value=float(spec.minimum), to_value=float(spec.maximum), step=0.0)]
    elif isinstance(spec.default, int) and not isinstance(spec.default, bool):
        descriptor.integer_range = [IntegerRange(
            from_value=int(spec.minimum), to_value=int(spec.maximum), step=1)]
    return descriptor


class DrStereoNode(Node):
    """
    The DR-Stereo depth node; ``kwargs`` go to :class:`rclpy.node.Node`.

    :param transport: the process's transport, for the log (default: from the environment).
    :raises ValueError: for invalid parameter values (the node does not start).
    """

    def __init__(self, node_name: str = NODE_NAME, *,
                 transport: Optional[TransportSettings] = None, **kwargs: Any) -> None:
        """Declare parameters, load the network and wire topics, worker and timer."""
        super().__init__(node_name, **kwargs)
        for spec in PARAMETERS:
            self.declare_parameter(spec.name, spec.default, _descriptor(spec))
        self._config = settings_from_parameters(self._parameter_values())
        self._estimator = create_estimator(self._config.model, self._config.processing,
                                           warn=self.get_logger().error)
        self._processor = StereoProcessor(self._estimator, self._config.processing)
        self._pipeline = SetPipeline(self._processor, rclpy_message_classes())
        self._stats = PipelineStats(STATS_WINDOW_SECONDS)
        self._sync_lock = threading.Lock()
        self._sizes_seen: set = set()
        self._warmed_up: set = set()
        self._warming: Optional[_WarmUp] = None
        self._logged_fallbacks: set = set()
        self._logged_downscale = math.nan
        self._sync = StereoSynchronizer(self._config.sync, on_time_jump=self._on_time_jump)
        output_qos = QoSProfile(depth=5, reliability=ReliabilityPolicy.RELIABLE)
        overrides = QoSOverridingOptions.with_default_policies()
        self._publishers_by_output = {  # one profile each: overrides change it in place
            out: self.create_publisher(OUTPUT_TYPES[out], out.value, copy.copy(output_qos),
                                       qos_overriding_options=overrides)
            for out in Output}
        self._diagnostics_pub = self.create_publisher(DiagnosticArray, DIAGNOSTICS_TOPIC, 10)
        self._worker = LatestWorker(self._process, on_error=self._on_worker_error,
                                    name='dr_stereo_worker')
        self._subscriptions_by_slot = self._subscribe(self._config.image_transport)
        self.add_on_set_parameters_callback(self._check_parameters)
        self.add_post_set_parameters_callback(self._apply_parameters)
        self._diagnostics_timer = self.create_timer(1.0, self._publish_diagnostics)
        weights = self._estimator.checkpoint or 'RANDOM WEIGHTS'
        self.get_logger().info(
            f'{self._estimator.describe()}; weights {weights}; inputs '
            f'{", ".join(self.resolve_topic_name(self._input_topic(s)) for s in Slot)} '
            f'({"approximate" if self._config.sync.approximate else "exact"} sync)')
        self._transport = transport or transport_in_force(os.environ)
        self.get_logger().info(f'transport: {self._transport.describe()}')
        self._log_unbounded_sync(self._config.sync)
        self._log_gate_warning()

    # --- wiring -------------------------------------------------------------
    def _input_topic(self, slot: Slot) -> str:
        """Return the (remappable) topic of ``slot``; compressed: image topic + ``/compressed``."""
        topic = INPUT_TOPICS[slot]
        if slot in IMAGE_SLOTS and self._config.image_transport == 'compressed':
            topic = self.resolve_topic_name(topic) + COMPRESSED_SUFFIX
        return topic

    def _subscribe(self, transport: str) -> Dict[Slot, Any]:
        image_type = CompressedImage if transport == 'compressed' else Image
        overrides = QoSOverridingOptions.with_default_policies()
        subscriptions = {}
        for slot in Slot:
            msg_type = CameraInfo if slot in (Slot.LEFT_INFO, Slot.RIGHT_INFO) else image_type
            subscriptions[slot] = self.create_subscription(
                msg_type, self._input_topic(slot),
                lambda msg, slot=slot: self._on_message(slot, msg),
                copy.copy(qos_profile_sensor_data), qos_overriding_options=overrides)
        return subscriptions

    def _parameter_values(self) -> Dict[str, Any]:
        return {spec.name: self.get_parameter(spec.name).value for spec in PARAMETERS}

    # --- parameters ------------------------------------------------------------
    def _check_parameters(self, params: List[Parameter]) -> SetParametersResult:
        values = self._parameter_values()
        values.update({p.name: p.value for p in params if p.name in values})
        try:
            settings_from_parameters(values)
        except ValueError as exc:
            return SetParametersResult(successful=False, reason=str(exc))
        return SetParametersResult(successful=True)

    def _apply_parameters(self, params: List[Parameter]) -> None:
        config = settings_from_parameters(self._parameter_values())
        self._processor.settings = config.processing
        if config.sync != self._config.sync:
            with self._sync_lock:
                self._sync.configure(config.sync)
            self._log_unbounded_sync(config.sync)
        self._config = config
        names = ', '.join(f'{p.name}={p.value!r}' for p in params)
        self.get_logger().info(f'parameters changed: {names}')
        self._log_gate_warning()

    def _log_gate_warning(self) -> None:
        warning = self._processor.gate_warning()
        if warning is not None:
            self.get_logger().warning(warning)

    def _log_unbounded_sync(self, sync) -> None:
        if sync.unbounded:
            self.get_logger().info(
                'approximate_sync with approximate_sync_tolerance_seconds 0.0: the nearest '
                'left/right stamps pair however far apart (as stereo_image_proc); set a '
                'tolerance below half the frame period to bound the gap')

    # --- input -----------------------------------------------------------------
    def _on_message(self, slot: Slot, msg: Any) -> None:
        now = time.monotonic()
        self._stats.input_received(slot, now)
        if slot is Slot.LEFT_INFO:
            self._warm_up_for(msg)
        with self._sync_lock:
            sets = self._sync.add(slot, msg)
        for synced in sets:
            self._on_set(synced, now)

    def _on_time_jump(self, slot: Slot, previous_ns: int, stamp_ns: int) -> None:
        self._log(self._stats.count_skip(
            Reason.TIME_JUMP_BACKWARDS,
            message=f'{self._input_topic(slot)} stamp went back from {previous_ns * 1e-9:.3f} '
                    f'to {stamp_ns * 1e-9:.3f} s (looping bag or restarted driver); '
                    'synchronisation was reset'))

    def _wanted_outputs(self) -> FrozenSet[Output]:
        wanted = {out for out, pub in self._publishers_by_output.items()
                  if pub.get_subscription_count() > 0}
        if not self._processor.settings.publish_points:
            wanted.discard(Output.POINTS)
        return frozenset(wanted)

    def _warm_up_for(self, info: Any) -> None:
        """Warm the network up for a CameraInfo's image size the first time it comes."""
        size = (int(info.height), int(info.width))
        if size in self._sizes_seen or min(size) < 1:
            return
        self._sizes_seen.add(size)
        if self._worker.idle:  # a set already waiting warms the size up itself
            self._worker.submit(_WarmUp(*size))

    def _on_set(self, synced: SyncedSet, now: float) -> None:
        self._stats.set_synced(now)
        if not self._wanted_outputs():
            self._stats.record(self._pipeline.run(synced, ()), now)
            return
        replaced = self._worker.submit(synced)
        self._stats.set_submitted(isinstance(replaced, SyncedSet))

    # --- worker ----------------------------------------------------------------
    def _process(self, item: Any) -> None:
        if isinstance(item, _WarmUp):
            self._run_warm_up(item)
            return
        self._process_set(item)

    def _run_warm_up(self, job: _WarmUp) -> None:
        self._warming = job
        started = time.monotonic()
        try:
            factor = self._processor.warm_up(job.height, job.width)
        except MemoryError as exc:
            self.get_logger().error(f'{job.width}x{job.height}: {exc}')
            return
        finally:
            self._warming = None
        self._warmed_up.add((job.height, job.width))
        self._report_network_state(factor)
        self.get_logger().info(f'warmed up for {job.width}x{job.height} pairs in '
                               f'{time.monotonic() - started:.1f} s')

    def _report_network_state(self, factor: Optional[float]) -> None:
        """Log, once each, a fused graph that runs eagerly and a new memory downscale."""
        fallbacks = getattr(self._estimator, 'fusion_fallbacks', dict)()
        for name, reason in fallbacks.items():
            if name not in self._logged_fallbacks:
                self._logged_fallbacks.add(name)
                self.get_logger().info(reason)
        requested = self._processor.settings.downscale
        if factor is not None and factor < requested and factor != self._logged_downscale:
            self._logged_downscale = factor
            budget_mb = getattr(self._estimator, 'memory_budget', 0) >> 20
            self.get_logger().info(
                f'the network runs at internal downscale {factor:g} (downscale '
                f'{requested:g} lowered to fit the {budget_mb} MiB memory budget, '
                'max_memory_mb); outputs stay at input resolution')

    def _process_set(self, synced: SyncedSet) -> None:
        outcome = self._pipeline.run(synced, self._wanted_outputs())
        if outcome.result is not None:
            self._report_network_state(outcome.result.internal_downscale)
        if outcome.skip is Reason.PROCESSING_ERROR and not self.context.ok():
            return  # shutting down: the failure is the finished context's, harmlessly
        for out, msg in outcome.messages.items():
            self._publishers_by_output[out].publish(msg)
        latency_ms = 1e-6 * (self.get_clock().now().nanoseconds - outcome.stamp_ns)
        for line in self._stats.record(outcome, time.monotonic(),
                                       latency_ms if outcome.published else None):
            self._log(line)

    def _on_worker_error(self, exc: Exception) -> None:
        if not self.context.ok():
            return  # shutting down: publishing into a finished context fails, harmlessly
        self._log(self._stats.record_error(f'unexpected {type(exc).__name__}: {exc}'))

    def _log(self, line: Optional[LogLine]) -> None:
        if line is None:
            return
        if line.is_error:
            self.get_logger().error(line.text())
        else:
            self.get_logger().warning(line.text())

    def bad_input_counts(self) -> Dict[Reason, int]:
        """Return the bad-input counters per reason (a ``str`` enum: 'fx_zero' works)."""
        return self._stats.bad_input_counts()

    @property
    def processor(self) -> StereoProcessor:
        """Return the processing core (its estimator and settings)."""
        return self._processor

    @property
    def counts(self) -> SetCounts:
        """Return the set counters (:class:`~dr_stereo_ros.processing.pipeline.SetCounts`)."""
        return self._stats.counts

    @property
    def stats(self) -> PipelineStats:
        """Return the counters, rates and latencies of the node's sets."""
        return self._stats

    @property
    def warmed_up_sizes(self) -> FrozenSet[tuple]:
        """Return the (height, width) sizes warmed up at their first CameraInfo."""
        return frozenset(self._warmed_up)

    @property
    def idle(self) -> bool:
        """Return True when the worker has nothing waiting or running."""
        return self._worker.idle

    @property
    def sync_stats(self) -> SyncStats:
        """Return a copy of the synchroniser's counters."""
        with self._sync_lock:
            return dataclasses.replace(self._sync.stats)

    def output_subscribers(self) -> Dict[Output, int]:
        """Return the number of subscribers of each output topic."""
        return {out: pub.get_subscription_count()
                for out, pub in self._publishers_by_output.items()}

    # --- diagnostics -----------------------------------------------------------
    def _publish_diagnostics(self) -> None:
        self._diagnostics_pub.publish(self.diagnostics())

    def diagnostics(self) -> DiagnosticArray:
        """Return the current DiagnosticArray (published every second)."""
        now = time.monotonic()
        values = self._stats.diagnostic_values(self.sync_stats, now)
        settings = self._processor.settings
        values.update({
            'gate_mode': settings.gate_mode.value,
            'gate.max_error_rate': f'{settings.max_error_rate:g}',
            'uncertainty': ('calibrated' if getattr(self._estimator, 'calibration', None)
                            is not None else 'raw'),
            'device': str(self._estimator.device), 'precision': self._estimator.precision,
            'weights': str(self._estimator.checkpoint or 'random initialisation'),
            'iterations': str(self._estimator.iterations),
            'downscale': f'{self._estimator.downscale:g}',
            'transport': self._transport.describe(),
            'state': ('ready' if self._warming is None else
                      f'warming up for {self._warming.width}x{self._warming.height}'),
            'max_memory_mb': str(self._processor.settings.max_memory_mb),
            'memory_budget_mb': str(getattr(self._estimator, 'memory_budget', 0) >> 20),
            'graph_fusion.eager': ', '.join(
                sorted(getattr(self._estimator, 'fusion_fallbacks', dict)())) or 'none',
        })
        level, problems = assess(self._stats.health(
            random_weights=self._estimator.checkpoint is None,
            subscribed=any(self.output_subscribers().values()), now=now))
        status = DiagnosticStatus(
            level=_DIAGNOSTIC_LEVELS[level],
            name=f'{self.get_fully_qualified_name()}: stereo depth',
            message='; '.join(problems) or 'ok', hardware_id=str(self._estimator.device),
            values=[KeyValue(key=k, value=v) for k, v in values.items()])
        array = DiagnosticArray(status=[status])
        array.header.stamp = self.get_clock().now().to_msg()
        return array

    def destroy_node(self) -> None:
        """Stop the worker, then destroy the node."""
        if not self._worker.stop(WORKER_STOP_SECONDS):
            self.get_logger().warning(
                f'the inference worker was still busy {WORKER_STOP_SECONDS:g} s after '
                'the stop request; destroying the node without waiting for it')
        super().destroy_node()
