"""Offline (:func:`replay_bag`, ROS-free) and live (:mod:`.live`) rosbag2 replay."""

from .errors import ReplayError
from .offline import replay_bag
from .report import ReplayReport
from .topics import find_stereo_topics, StereoTopics, TopicChoice

__all__ = ['ReplayError', 'ReplayReport', 'StereoTopics', 'TopicChoice', 'find_stereo_topics',
           'replay_bag']
