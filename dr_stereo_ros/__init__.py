"""dr_stereo_ros: DR-Stereo disparity, uncertainty and depth for ROS 2."""

__version__ = '0.1.0'
