"""Turn a graph YAML into ``ros2 launch`` actions (imports launch / launch_ros when called).

Used by ``launch/graph.launch.py`` and ``launch/replay.launch.py`` so that the
launch files and ``physguide run`` start exactly the same nodes with the same
parameters.
"""

from __future__ import annotations

from typing import Any, Mapping

from . import rosenv
from .graph import GraphConfig, load_graph


def network_actions() -> list:
    """SetEnvironmentVariable actions for the loopback-only defaults (kept where already set)."""
    from launch.actions import SetEnvironmentVariable
    from launch.substitutions import EnvironmentVariable
    return [SetEnvironmentVariable(key, EnvironmentVariable(key, default_value=value))
            for key, value in rosenv.network_defaults().items()]


def node_actions(graph: GraphConfig, output: str = 'screen') -> list:
    """One launch_ros Node action per graph node."""
    from launch_ros.actions import Node
    actions = []
    for entry in graph.nodes:
        actions.append(Node(
            package=entry.package, executable=entry.executable, name=entry.name,
            namespace=graph.namespace or '', output=output,
            parameters=[dict(entry.parameters)] if entry.parameters else [],
            remappings=list(entry.remappings.items())))
    return actions


def graph_from_launch(config_path: str, overrides: Mapping[str, Any] | None = None) -> GraphConfig:
    """Load the graph for a launch file, with ``node.param`` overrides from launch arguments."""
    graph = load_graph(config_path)
    return graph.with_overrides(dict(overrides)) if overrides else graph
