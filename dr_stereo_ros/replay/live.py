"""
``dr-stereo-replay --live``: publish a bag's stereo inputs over ROS, like ``ros2 bag play``.

The only module of :mod:`dr_stereo_ros.replay` that needs rclpy.
"""

from __future__ import annotations

from dataclasses import dataclass
import enum
from pathlib import Path
import time
from typing import Any, Callable, Dict, Optional, TYPE_CHECKING, Union

from .bag import open_reader, read_messages, topic_connections, topic_types
from .errors import ReplayError
from .topics import COMPRESSED_IMAGE_TYPE, find_stereo_topics, TopicChoice
from .. import ranges
from ..processing.parameters import load_parameters_file
from ..processing.sync import Slot
from ..processing.topics import Output, output_topic

if TYPE_CHECKING:
    from ..ros.sender import StereoSender


class LivePacing(str, enum.Enum):
    """
    What decides when the next set goes out.

    :cvar NODE: the bag's clock, and each set after the node's disparity for the one
        before (bounded by ``output_timeout``): every set is processed.
    :cvar CLOCK: the bag's clock only, like ``ros2 bag play``; a node slower than the
        bag keeps the newest set, as with a live camera.
    """

    NODE = 'node'
    CLOCK = 'clock'


@dataclass(frozen=True)
class LiveSettings:
    """
    How to play a bag live.

    :ivar rate: speed factor, > 0; ``loop``: start again at the end.
    :ivar namespace: where the node's input names resolve (e.g. '/stereo').
    :ivar wait_for_subscribers: seconds to wait at most; ``qos_depth``: publisher history.
    :ivar subscriber_check: seconds after an unwaited start to warn (0: no check).
    :ivar pace: :class:`LivePacing`; ``output_timeout``: seconds to wait for one output.
    :raises ValueError: for values out of range.
    """

    rate: float = 1.0
    loop: bool = False
    namespace: str = ''
    wait_for_subscribers: float = 10.0
    qos_depth: int = 10
    subscriber_check: float = 2.0
    pace: LivePacing = LivePacing.NODE
    output_timeout: float = 60.0

    def __post_init__(self) -> None:
        ranges.PLAYBACK_RATE.check(self.rate, 'rate')
        ranges.WAIT_SECONDS.check(self.wait_for_subscribers, 'wait_for_subscribers')
        ranges.OUTPUT_TIMEOUT_SECONDS.check(self.output_timeout, 'output_timeout')
        object.__setattr__(self, 'pace', LivePacing(self.pace))
        ranges.SUBSCRIBER_CHECK_SECONDS.check(self.subscriber_check)
        ranges.QOS_DEPTH.check(self.qos_depth)


def bag_params_file(path: Union[str, Path]) -> Optional[Path]:
    """Return ``<bags>/params/<bag name>.yaml`` of a bag directory or file, or None."""
    bag = Path(path)
    if bag.is_file():
        bag = bag.parent
    candidate = bag.parent / 'params' / f'{bag.name}.yaml'
    return candidate if candidate.is_file() else None


def transport_note(image_types: Dict[Slot, str], params_file: Optional[Path] = None) -> str:
    """Return a note on the image transport of ``image_types`` and the node's setting."""
    transports = {slot: 'compressed' if msgtype == COMPRESSED_IMAGE_TYPE else 'raw'
                  for slot, msgtype in image_types.items()}
    if len(set(transports.values())) > 1:
        sides = ', '.join(f'{slot.value.split("_")[0]} {transport}'
                          for slot, transport in transports.items())
        return (f'warning: the bag mixes image transports ({sides}); the node subscribes '
                'to one image_transport for both images, so no set will be synchronised')
    transport = next(iter(transports.values()), 'raw')
    suggestion = None
    if params_file is not None:
        try:
            if load_parameters_file(params_file).get('image_transport', 'raw') == transport:
                suggestion = f'--params-file {params_file}'
        except (OSError, ValueError):
            pass
    if transport == 'raw':
        return ('publishing raw images (.../image_rect): the node takes them with its '
                'default image_transport:=raw' + (f' (or {suggestion})' if suggestion else ''))
    return ('publishing compressed images (.../image_rect/compressed): start the node with '
            '-p image_transport:=compressed' + (f' or {suggestion}' if suggestion else ''))


def play_bag(path: Union[str, Path], settings: LiveSettings = LiveSettings(),
             topics: TopicChoice = TopicChoice(), *, args: Any = None,
             log: Callable[[str], None] = print) -> int:
    """
    Publish a bag's stereo topics to its end (or forever with ``loop``); return the count.

    :param args: ROS arguments for ``rclpy.init``; ``log`` receives progress lines.
    :raises ReplayError: for an unusable bag or topics.
    """
    import rclpy  # lazy: offline replay must work without a ROS middleware
    from rclpy.executors import ExternalShutdownException
    from ..ros.sender import StereoSender

    reader = open_reader(path)
    try:
        types = topic_types(reader)
        stereo = find_stereo_topics(types, topics)
        slots = stereo.slots()
        compressed = [slot for topic, slot in slots.items()
                      if types[topic] == COMPRESSED_IMAGE_TYPE]
        connections = topic_connections(reader, slots)
        context = rclpy.Context()
        rclpy.init(args=args, context=context)
        published = [0]  # counted as they go: an interrupt keeps the count

        def after_publish() -> None:
            published[0] += 1
            check()

        try:
            node = rclpy.create_node('dr_stereo_replay', context=context)
            sender = StereoSender(node, settings.namespace, compressed=compressed,
                                  depth=settings.qos_depth)
            publishers = {topic: sender.publishers[slot] for topic, slot in slots.items()}
            log('publishing ' + ', '.join(f'{t} -> {p.topic_name}'
                                          for t, p in publishers.items()))
            log(transport_note({slot: str(types[topic]) for topic, slot in slots.items()
                                if slot in (Slot.LEFT_IMAGE, Slot.RIGHT_IMAGE)},
                               bag_params_file(path)))
            pacer = (_OutputPacer(node, context, settings, log)
                     if settings.pace is LivePacing.NODE else None)
            _wait_for_subscribers(sender, settings.wait_for_subscribers, log)
            check = _SubscriberCheck(sender, 0.0 if settings.wait_for_subscribers
                                     else settings.subscriber_check, log)
            set_topic = next(t for t, slot in slots.items() if slot is Slot.LEFT_IMAGE)
            play_messages(reader, connections, publishers, settings, context.ok,
                          after_publish, wait_for_output=pacer, set_topic=set_topic)
            check(final=True)
            sender.wait_for_acks(5.0)
            node.destroy_node()
        except (KeyboardInterrupt, ExternalShutdownException):
            pass
        finally:
            rclpy.try_shutdown(context=context)
        log(f'published {published[0]} messages')
        return published[0]
    finally:
        reader.close()


def _wait_for_subscribers(sender: StereoSender, timeout: float,
                          log: Callable[[str], None]) -> None:
    waiting = sender.wait_for_subscribers(timeout, log, hint='--wait-for-subscribers')
    if waiting and timeout > 0:
        log(f'warning: no subscriber on {", ".join(waiting)} after {timeout:g} s: is '
            'dr_stereo_node running in that namespace, with the matching '
            'image_transport and ROS_DOMAIN_ID? Starting anyway')


class _OutputPacer:
    """Count the node's disparity outputs; wait (bounded) until they reach a number of sets."""

    def __init__(self, node: Any, context: Any, settings: LiveSettings,
                 log: Callable[[str], None]) -> None:
        from rclpy.executors import SingleThreadedExecutor
        from stereo_msgs.msg import DisparityImage
        from ..ros.sender import reliable_qos
        self.topic = output_topic(settings.namespace, Output.DISPARITY.value)
        self.timeout = settings.output_timeout
        self.log = log
        self.received = 0
        self.unpaced = False
        self.subscription = node.create_subscription(
            DisparityImage, self.topic, self._count, reliable_qos(settings.qos_depth), raw=True)
        self.node = node
        self.executor = SingleThreadedExecutor(context=context)
        self.executor.add_node(node)
        log(f"pacing: each set after the node's {self.topic} for the one before "
            f"(--pace node, at most {self.timeout:g} s each; --pace clock: the bag's clock "
            'only)')

    def _count(self, _message: Any) -> None:
        self.received += 1

    def __call__(self, sets_sent: int) -> float:
        """Wait until ``sets_sent`` outputs arrived (or the timeout); return the seconds waited."""
        start = time.monotonic()
        if self.unpaced:
            return 0.0
        if not self.node.count_publishers(self.topic):
            self.unpaced = True
            self.log(f"warning: nothing publishes {self.topic}: playing by the bag's clock "
                     '(is dr_stereo_node running in that namespace?)')
            return 0.0
        deadline = start + self.timeout
        while self.received < sets_sent and self.executor.context.ok():
            remaining = deadline - time.monotonic()
            if remaining <= 0:
                self.log(f'warning: no {self.topic} for set {sets_sent} within '
                         f'{self.timeout:g} s (--output-timeout); sending the next set')
                self.received = sets_sent  # a set the node rejected: do not wait again
                break
            self.executor.spin_once(timeout_sec=min(remaining, 0.05))
        return time.monotonic() - start


class _SubscriberCheck:
    """Warn once about topics without a subscriber ``after`` seconds from the start."""

    def __init__(self, sender: StereoSender, after: float,
                 log: Callable[[str], None]) -> None:
        self.sender = sender
        self.start = time.monotonic()
        self.due = self.start + after
        self.done = not after > 0
        self.log = log

    def __call__(self, final: bool = False) -> None:
        now = time.monotonic()
        if self.done or (now < self.due and not final):
            return
        self.done = True
        waiting = self.sender.unmatched()
        if waiting:
            self.log(f'warning: no subscriber on {", ".join(waiting)} {now - self.start:.1f} s '
                     'after the start: is dr_stereo_node running in that namespace, with the '
                     'matching image_transport and ROS_DOMAIN_ID? (--wait-for-subscribers '
                     'SECONDS waits for it)')


def play_messages(reader: Any, connections: Any, publishers: Dict[str, Any],
                  settings: LiveSettings, running: Callable[[], bool],
                  after_publish: Callable[[], None] = lambda: None, *,
                  wait_for_output: Optional[Callable[[int], float]] = None,
                  set_topic: Optional[str] = None,
                  clock: Callable[[], float] = time.monotonic,
                  sleep: Callable[[float], None] = time.sleep) -> int:
    """
    Publish messages at ``(t_k - t_0) / rate`` into each pass; return how many.

    :param publishers: topic -> ``publish(bytes)``; ``running``: False stops.
    :param wait_for_output: called with the sets sent so far before each ``set_topic``
        message after the first and at the end; returns the seconds it waited, by which
        later messages move.
    :raises ReplayError: when the stereo topics hold no messages.
    """
    published = sets = 0
    while True:
        count = 0
        first_log: Optional[int] = None
        start = clock()
        for connection, log_time, data in read_messages(reader, connections):
            if not running():
                return published
            if first_log is None:
                first_log = log_time
            if connection.topic == set_topic:
                if sets and wait_for_output is not None:
                    start += wait_for_output(sets)
                sets += 1
            delay = start + (log_time - first_log) * 1e-9 / settings.rate - clock()
            if delay > 0:
                sleep(delay)
            publishers[connection.topic].publish(bytes(data))
            count += 1
            published += 1
            after_publish()
        if count == 0:
            msg = f'{reader.path}: the stereo topics hold no messages'
            raise ReplayError(msg)
        if not settings.loop or not running():
            if sets and wait_for_output is not None and running():
                wait_for_output(sets)  # the last set's output, before saying it is done
            return published
