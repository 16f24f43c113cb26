"""The one sender of stereo sets over ROS: the node's four inputs on a node of the caller."""

from __future__ import annotations

import time
from typing import Any, Callable, Collection, Dict, List, Mapping, Optional, Union

from rclpy.duration import Duration
from rclpy.node import Node
from rclpy.qos import QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import CameraInfo, CompressedImage, Image

from ..processing.sync import Slot
from ..processing.topics import IMAGE_SLOTS, input_topic, INPUT_TOPICS

#: After every input has a subscriber (this side's view), how long the subscribers'
#: side may take to match ours: a best-effort reader drops what comes sooner.
MATCH_SETTLE_SECONDS = 0.5
#: How often a wait polls the subscription counts.
POLL_SECONDS = 0.02


def reliable_qos(depth: int) -> QoSProfile:
    """Return a reliable QoS of history ``depth``."""
    return QoSProfile(depth=depth, reliability=ReliabilityPolicy.RELIABLE)


class StereoSender:
    """
    Reliable publishers of the node's inputs on ``node``, under ``namespace``.

    :param compressed: True (both images) or the image slots sent as CompressedImage.
    :param depth: each publisher's history depth.
    """

    def __init__(self, node: Node, namespace: str = '', *,
                 compressed: Union[bool, Collection[Slot]] = False, depth: int = 10) -> None:
        packed = set(IMAGE_SLOTS) if compressed is True else set(compressed or ())
        qos = reliable_qos(depth)
        self.publishers: Dict[Slot, Any] = {
            slot: node.create_publisher(_message_type(slot, slot in packed),
                                        input_topic(slot, slot in packed, namespace), qos)
            for slot in INPUT_TOPICS}

    def unmatched(self) -> List[str]:
        """Return the topics that have no subscriber yet."""
        return [p.topic_name for p in self.publishers.values() if not p.get_subscription_count()]

    def wait_for_subscribers(self, timeout: float,
                             log: Optional[Callable[[str], None]] = None, *,
                             hint: str = '', settle: float = MATCH_SETTLE_SECONDS) -> List[str]:
        """
        Wait at most ``timeout`` s for a subscriber on every input, then ``settle`` s.

        ``log`` gets one line naming the topics waited for (``hint`` in parentheses).
        :return: the topics still without a subscriber (empty: all matched).
        """
        if timeout <= 0:
            return self.unmatched()
        deadline = time.monotonic() + timeout
        waiting = self.unmatched()
        if waiting and log is not None:
            log(f'waiting up to {timeout:g} s for the node to subscribe to '
                f'{", ".join(waiting)}' + (f' ({hint})' if hint else ''))
        while waiting and time.monotonic() <= deadline:
            time.sleep(POLL_SECONDS)
            waiting = self.unmatched()
        if not waiting:
            time.sleep(settle)
        return waiting

    def publish(self, messages: Mapping[Slot, Any]) -> None:
        """Publish ``messages`` (message objects or serialized bytes) in their order."""
        for slot, message in messages.items():
            self.publishers[slot].publish(message)

    def wait_for_acks(self, seconds: float) -> bool:
        """Wait at most ``seconds`` per input for reliable readers; return True if all acked."""
        timeout = Duration(seconds=seconds)  # every publisher waits, even after a miss
        acked = [p.wait_for_all_acked(timeout) for p in self.publishers.values()]
        return all(acked)


def _message_type(slot: Slot, compressed: bool) -> type:
    if slot in IMAGE_SLOTS:
        return CompressedImage if compressed else Image
    return CameraInfo
