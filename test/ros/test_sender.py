"""The stereo sender: the node's four inputs under a namespace, a bounded wait, one set."""

from dr_stereo_ros.processing.sync import Slot
from dr_stereo_ros.processing.topics import input_topic, INPUT_TOPICS
from dr_stereo_ros.ros.messages import rclpy_message_classes
from dr_stereo_ros.ros.sender import reliable_qos, StereoSender
import pytest
import rclpy
from rclpy.executors import SingleThreadedExecutor
from rclpy.serialization import serialize_message
from sensor_msgs.msg import CameraInfo, CompressedImage, Image
from stereo_messages import motorcycle_infos


@pytest.fixture
def node():
    """Yield a node in a context of its own."""
    context = rclpy.Context()
    rclpy.init(context=context)
    created = rclpy.create_node('sender_test', context=context)
    try:
        yield created
    finally:
        created.destroy_node()
        rclpy.try_shutdown(context=context)


def test_the_inputs_follow_the_namespace_and_the_compressed_slots(node):
    """Each slot gets its topic under the namespace; only the named images are compressed."""
    sender = StereoSender(node, '/cam/', compressed=[Slot.RIGHT_IMAGE])
    names = {slot: p.topic_name for slot, p in sender.publishers.items()}
    assert names == {slot: input_topic(slot, slot is Slot.RIGHT_IMAGE, '/cam')
                     for slot in INPUT_TOPICS}
    types = {slot: p.msg_type for slot, p in sender.publishers.items()}
    assert types == {Slot.LEFT_IMAGE: Image, Slot.RIGHT_IMAGE: CompressedImage,
                     Slot.LEFT_INFO: CameraInfo, Slot.RIGHT_INFO: CameraInfo}
    both = StereoSender(node, '/both', compressed=True)
    assert all(both.publishers[slot].msg_type is CompressedImage
               for slot in (Slot.LEFT_IMAGE, Slot.RIGHT_IMAGE))


def test_the_wait_is_bounded_and_names_the_topics(node):
    """Nobody subscribed: one log line names every topic; the unmatched ones are returned."""
    sender = StereoSender(node, '/nobody')
    lines = []
    waiting = sender.wait_for_subscribers(0.2, lines.append, hint='--wait')
    assert sorted(waiting) == sorted(f'/nobody/{topic}' for topic in INPUT_TOPICS.values())
    assert lines == [f'waiting up to 0.2 s for the node to subscribe to {", ".join(waiting)} '
                     '(--wait)']
    assert sender.wait_for_subscribers(0.0, lines.append) == waiting and len(lines) == 1


def test_a_set_of_messages_and_bytes_reaches_the_subscribers(node):
    """After the wait every input is matched; message objects and serialized bytes arrive."""
    received = {}
    subscriptions = [node.create_subscription(
        CameraInfo if 'info' in name else Image, f'/set/{name}',
        lambda msg, slot=slot: received.setdefault(slot, msg), reliable_qos(10))
        for slot, name in INPUT_TOPICS.items()]
    sender = StereoSender(node, '/set')
    assert sender.wait_for_subscribers(10.0, settle=0.1) == []
    left, right = motorcycle_infos(rclpy_message_classes(), 48, 64)
    sender.publish({Slot.LEFT_INFO: left, Slot.RIGHT_INFO: serialize_message(right)})
    executor = SingleThreadedExecutor(context=node.context)
    executor.add_node(node)
    for _ in range(200):
        if len(received) == 2:
            break
        executor.spin_once(timeout_sec=0.05)
    executor.shutdown()
    assert set(received) == {Slot.LEFT_INFO, Slot.RIGHT_INFO}
    assert received[Slot.RIGHT_INFO].p[2] == pytest.approx(right.p[2])
    assert sender.wait_for_acks(1.0)
    for subscription in subscriptions:
        node.destroy_subscription(subscription)
