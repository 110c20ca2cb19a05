"""Start the physguide graph on live input.

    ros2 launch physguide_bringup graph.launch.py [config:=<graph.yaml>]

The graph and its parameters come from the same YAML that `physguide run`
reads (default: config/graph.yaml of this package). DDS stays on this machine
unless ROS_AUTOMATIC_DISCOVERY_RANGE / FASTDDS_DEFAULT_PROFILES_FILE are set.
"""

import os

from ament_index_python.packages import get_package_share_directory
from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument, OpaqueFunction
from launch.substitutions import LaunchConfiguration

from physguide_bringup.launch_support import graph_from_launch, network_actions, node_actions


def _nodes(context):
    config = LaunchConfiguration('config').perform(context)
    return node_actions(graph_from_launch(config))


def generate_launch_description():
    share = get_package_share_directory('physguide_bringup')
    return LaunchDescription([
        DeclareLaunchArgument('config', default_value=os.path.join(share, 'config', 'graph.yaml'),
                              description='graph YAML: nodes and their ros__parameters'),
        *network_actions(),
        OpaqueFunction(function=_nodes),
    ])
