"""Replay a bag through the physguide graph and record the outputs.

    ros2 launch physguide_bringup replay.launch.py bag:=<bag dir> [output:=<new bag dir>]
        [rate:=1.0] [config:=<replay graph.yaml>] [stop_when_played:=true]

The graph comes from the same YAML that `physguide run` reads (default
config/replay.yaml): bag_player plays `bag`, bag_recorder writes `output`.
The launch ends when the bag has been played (bag_player exits 0), after the graph's drain
time; it exits 1 when the player fails (no such bag, a corrupt bag, ...).
"""

import os

from ament_index_python.packages import get_package_share_directory
from launch import LaunchDescription
from launch.actions import (DeclareLaunchArgument, EmitEvent, LogInfo, OpaqueFunction, RegisterEventHandler,
                            TimerAction)
from launch.event_handlers import OnProcessExit
from launch.events import Shutdown
from launch.substitutions import LaunchConfiguration

from physguide_bringup.launch_support import graph_from_launch, network_actions, node_actions


class PlaybackFailed(RuntimeError):
    """The bag player ended with an error: `ros2 launch` reports it and exits 1."""


def _after_playback(event, context, drain_s: float, stop: bool):
    if event.returncode != 0:
        # an exception in an event handler is how a launch file makes `ros2 launch` exit 1
        raise PlaybackFailed(f'{event.action.name} exited with code {event.returncode}: the bag was not '
                             'played (see its log above)')
    if not stop:
        return [LogInfo(msg='bag played; the graph keeps running (stop_when_played:=false)')]
    return [LogInfo(msg=f'bag played; stopping the graph in {drain_s:g} s'),
            TimerAction(period=drain_s,              # let the last outputs reach the recorder
                        actions=[EmitEvent(event=Shutdown(reason='bag played'))])]


def _nodes(context):
    overrides = {'bag_player.bag': LaunchConfiguration('bag').perform(context),
                 'bag_player.rate': float(LaunchConfiguration('rate').perform(context))}
    output = LaunchConfiguration('output').perform(context)
    if output:
        overrides['bag_recorder.output'] = output
    graph = graph_from_launch(LaunchConfiguration('config').perform(context), overrides)
    actions = node_actions(graph)
    player = [a for a, e in zip(actions, graph.nodes) if e.name in graph.stop_when_finished]
    stop = LaunchConfiguration('stop_when_played').perform(context).lower() not in ('false', '0', 'no')
    for action in player:
        actions.append(RegisterEventHandler(OnProcessExit(
            target_action=action,
            on_exit=lambda event, ctx, drain=graph.drain_s: _after_playback(event, ctx, drain, stop))))
    return actions


def generate_launch_description():
    share = get_package_share_directory('physguide_bringup')
    return LaunchDescription([
        DeclareLaunchArgument('bag', description='rosbag2 bag directory to play'),
        DeclareLaunchArgument('output', default_value='',
                              description='bag directory to record the outputs to (must not exist); '
                                          'empty: the config default'),
        DeclareLaunchArgument('rate', default_value='1.0', description='playback speed factor'),
        DeclareLaunchArgument('stop_when_played', default_value='true',
                              description='end the launch (after the drain time) once the bag is played; '
                                          'false: keep the graph running (launch_testing ends it)'),
        DeclareLaunchArgument('config', default_value=os.path.join(share, 'config', 'replay.yaml'),
                              description='replay graph YAML'),
        *network_actions(),
        OpaqueFunction(function=_nodes),
    ])
