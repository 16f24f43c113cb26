"""
Start ``dr_stereo_node`` with a parameters file, in a namespace.

Examples::

    ros2 launch dr_stereo_ros dr_stereo.launch.py namespace:=/stereo
    ros2 launch dr_stereo_ros dr_stereo.launch.py params_file:=my.yaml use_sim_time:=true
    ros2 launch dr_stereo_ros dr_stereo.launch.py namespace:=/stereo \
        left_namespace:=/camera/left right_namespace:=/camera/right

``left_namespace`` and ``right_namespace`` (as in stereo_image_proc's launch file)
say where each camera's ``image_rect`` (and ``image_rect/compressed``) and
``camera_info`` are; relative names resolve in ``namespace``.

The default parameters file is the installed ``config/dr_stereo.yaml``; its
``/**/dr_stereo_node`` key applies in any namespace.

Unless you set a Fast DDS profile or transport of your own (or another rmw), the
nodes this launch starts send with the bundled Fast DDS profile (full-size images
and depth maps between processes; docs/transport.md): a camera driver added to
this launch description gets it too.
"""

import os

from ament_index_python.packages import get_package_share_directory
from dr_stereo_ros.transport import bundled_profile_variables, transport_in_force
from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument, SetEnvironmentVariable
from launch.substitutions import LaunchConfiguration
from launch_ros.actions import Node
from launch_ros.parameter_descriptions import ParameterValue

PACKAGE = 'dr_stereo_ros'
EXECUTABLE = 'dr_stereo_node'
#: The node's input topics under each camera's namespace.
CAMERA_TOPICS = ('image_rect', 'image_rect/compressed', 'camera_info')


def camera_remappings(side: str, camera_namespace: LaunchConfiguration) -> list:
    """Remap the node's ``<side>/<topic>`` inputs into ``camera_namespace``."""
    return [(f'{side}/{topic}', [camera_namespace, f'/{topic}']) for topic in CAMERA_TOPICS]


def generate_launch_description() -> LaunchDescription:
    """Return the launch description: five arguments, the transport and the node."""
    default_params = os.path.join(get_package_share_directory(PACKAGE), 'config',
                                  'dr_stereo.yaml')
    namespace = LaunchConfiguration('namespace')
    params_file = LaunchConfiguration('params_file')
    use_sim_time = LaunchConfiguration('use_sim_time')
    remappings = (camera_remappings('left', LaunchConfiguration('left_namespace'))
                  + camera_remappings('right', LaunchConfiguration('right_namespace')))
    transport = [SetEnvironmentVariable(name, value) for name, value in
                 bundled_profile_variables(transport_in_force(os.environ)).items()]
    return LaunchDescription(transport + [
        DeclareLaunchArgument(
            'namespace', default_value='',
            description='namespace of the node, its inputs (left/image_rect, ...) and '
                        'outputs (disparity, depth, ...), e.g. /stereo'),
        DeclareLaunchArgument(
            'params_file', default_value=default_params,
            description='dr_stereo_node parameters YAML (a /**/dr_stereo_node key applies '
                        'in any namespace)'),
        DeclareLaunchArgument(
            'use_sim_time', default_value='false', choices=['true', 'false'],
            description='use the /clock topic (bag playback with --clock) as time'),
        DeclareLaunchArgument(
            'left_namespace', default_value='left',
            description='namespace of the left image_rect and camera_info (relative names '
                        'resolve in namespace), e.g. /camera/left'),
        DeclareLaunchArgument(
            'right_namespace', default_value='right',
            description='namespace of the right image_rect and camera_info, e.g. '
                        '/camera/right'),
        Node(
            package=PACKAGE, executable=EXECUTABLE, namespace=namespace, output='screen',
            emulate_tty=True, remappings=remappings,
            parameters=[params_file,
                        {'use_sim_time': ParameterValue(use_sim_time, value_type=bool)}]),
    ])
