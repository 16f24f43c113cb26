"""
Offline and live rosbag2 replay of DR-Stereo over the shared processing core.

:func:`replay_bag` is the offline replay (ROS-free); ``play_bag`` in :mod:`.live`
publishes a bag over ROS (needs rclpy); ``dr-stereo-replay`` is
:mod:`dr_stereo_ros.commands.replay`.
"""

from .errors import ReplayError
from .offline import replay_bag
from .report import ReplayReport
from .topics import find_stereo_topics, StereoTopics, TopicChoice

__all__ = ['ReplayError', 'ReplayReport', 'StereoTopics', 'TopicChoice', 'find_stereo_topics',
           'replay_bag']
