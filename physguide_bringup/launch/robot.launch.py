"""Start the physguide graph through to a humanoid robot (physics_tracker -> robot_retargeter).

    ros2 launch physguide_bringup robot.launch.py [robot:=g1|h1|<mapping.yaml>] [config:=<graph.yaml>]
        [robot_topic:=<topic for the robot's JointState commands>]

The graph and its parameters come from the same YAML that `physguide run` reads (default:
config/robot.yaml of this package). DDS stays on this machine unless
ROS_AUTOMATIC_DISCOVERY_RANGE / FASTDDS_DEFAULT_PROFILES_FILE are set.
"""

import os
from dataclasses import replace

from ament_index_python.packages import get_package_share_directory
from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument, OpaqueFunction
from launch.substitutions import LaunchConfiguration

from physguide_bringup.launch_support import graph_from_launch, network_actions, node_actions


def _nodes(context):
    overrides = {'robot_retargeter.robot': LaunchConfiguration('robot').perform(context)}
    graph = graph_from_launch(LaunchConfiguration('config').perform(context), overrides)
    topic = LaunchConfiguration('robot_topic').perform(context)
    if topic:
        nodes = tuple(replace(e, remappings={**e.remappings, 'robot/joint_states': topic})
                      if e.name == 'robot_retargeter' else e for e in graph.nodes)
        graph = replace(graph, nodes=nodes)
    return node_actions(graph)


def generate_launch_description():
    share = get_package_share_directory('physguide_bringup')
    return LaunchDescription([
        DeclareLaunchArgument('config', default_value=os.path.join(share, 'config', 'robot.yaml'),
                              description='graph YAML: nodes and their ros__parameters'),
        DeclareLaunchArgument('robot', default_value='g1', description='g1, h1 or a robot mapping YAML file'),
        DeclareLaunchArgument('robot_topic', default_value='',
                              description='remap robot/joint_states to this topic (empty: keep)'),
        *network_actions(),
        OpaqueFunction(function=_nodes),
    ])
