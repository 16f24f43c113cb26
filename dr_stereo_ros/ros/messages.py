"""The rclpy message classes for :class:`~dr_stereo_ros.processing.MessageClasses`."""

from __future__ import annotations

import array

from builtin_interfaces.msg import Time
from sensor_msgs.msg import CameraInfo, Image, PointCloud2, PointField, RegionOfInterest
from std_msgs.msg import Header
from stereo_msgs.msg import DisparityImage

from ..processing.messages import MessageClasses


def _uint8_array(data: bytes) -> array.array:
    return array.array('B', data)


def _float64_sequence(values) -> array.array:
    return array.array('d', [float(v) for v in values])


def rclpy_message_classes() -> MessageClasses:
    """Return the factory that builds rclpy messages."""
    return MessageClasses(time=Time, header=Header, image=Image, camera_info=CameraInfo,
                          region_of_interest=RegionOfInterest,
                          disparity_image=DisparityImage, point_cloud2=PointCloud2,
                          point_field=PointField, uint8_array=_uint8_array,
                          float64_sequence=_float64_sequence)
