"""Bag replay: which topics are the stereo inputs, and the errors when unclear."""

from dr_stereo_ros.replay import find_stereo_topics, ReplayError, TopicChoice
import pytest


def test_topics_found_from_types_and_names():
    """Rectified beats raw, raw beats compressed, infos follow their image's prefix."""
    available = {
        '/a/left/image_raw': 'sensor_msgs/msg/Image',
        '/a/left/image_rect': 'sensor_msgs/msg/Image',
        '/a/left/image_rect/compressed': 'sensor_msgs/msg/CompressedImage',
        '/a/right/image_rect/compressed': 'sensor_msgs/msg/CompressedImage',
        '/a/left/camera_info': 'sensor_msgs/msg/CameraInfo',
        '/b/left/camera_info': 'sensor_msgs/msg/CameraInfo',
        '/a/right/camera_info': 'sensor_msgs/msg/CameraInfo',
        '/a/leftover': 'std_msgs/msg/String',
    }
    topics = find_stereo_topics(available)
    assert topics.left_image == '/a/left/image_rect'
    assert topics.right_image == '/a/right/image_rect/compressed'
    assert topics.left_info == '/a/left/camera_info'
    assert topics.right_type == 'sensor_msgs/msg/CompressedImage'
    assert topics.namespace() == '/a'
    chosen = find_stereo_topics(available, TopicChoice(left_image='/a/left/image_raw'))
    assert chosen.left_image == '/a/left/image_raw'


@pytest.mark.parametrize('available, choice, message', [
    ({'/l/image': 'sensor_msgs/msg/Image'}, TopicChoice(), 'no left image topic found'),
    ({'/left/a': 'sensor_msgs/msg/Image', '/left/b': 'sensor_msgs/msg/Image',
      '/right/a': 'sensor_msgs/msg/Image'}, TopicChoice(), 'several left image topics'),
    ({'/x': 'std_msgs/msg/String'}, TopicChoice(left_image='/x'), "message type 'std_msgs"),
    ({}, TopicChoice(right_info='/nope'), "'/nope' (--right-info-topic) is not in the bag"),
])
def test_topic_errors_say_what_and_which_flag(available, choice, message):
    """Missing, ambiguous or mistyped topics give an actionable error."""
    with pytest.raises(ReplayError, match='--') as info:
        find_stereo_topics(available, choice)
    assert message in str(info.value)
