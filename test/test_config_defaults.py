"""One source of truth for the live defaults: the parameters listed in the shipped live graph
YAMLs are the nodes' declared defaults (the YAMLs mirror them, as the README says)."""

import pytest
import yaml

from helpers import CONFIG

from physguide_bringup.registry import load_class, lookup
from physguide_physics.datadir import default_data_dir

LIVE = ['graph.yaml', 'robot.yaml', 'camera.yaml']


def _declared(executable: str) -> dict:
    import rclpy
    context = rclpy.Context()
    rclpy.init(context=context)
    try:
        node = load_class(lookup(executable))(node_name=f'defaults_{executable}', context=context)
        try:
            return {name: p.value for name, p in node._parameters.items()}
        finally:
            node.destroy_node()
    finally:
        context.try_shutdown()


@pytest.mark.parametrize('config', LIVE)
def test_live_graph_yaml_mirrors_the_declared_defaults(config):
    cfg = yaml.safe_load((CONFIG / config).read_text())
    checked = 0
    for entry in cfg['graph']['nodes']:
        params = (cfg.get(entry['name']) or {}).get('ros__parameters', {})
        if not params:
            continue
        if entry['executable'] == 'robot_retargeter' and (default_data_dir() is None
                                                          or not (default_data_dir() / 'robots').is_dir()):
            continue
        declared = _declared(entry['executable'])
        for name, value in params.items():
            assert name in declared, f'{config}: {entry["name"]}.{name} is not a parameter of the node'
            want = declared[name]
            if isinstance(want, float):
                assert float(value) == pytest.approx(want), f'{config}: {entry["name"]}.{name}'
            else:
                assert value == want, f'{config}: {entry["name"]}.{name} = {value!r}, the node declares {want!r}'
            checked += 1
    assert checked > 5


def _with_parameter(executable: str, name: str, value, read):
    """``read(node)`` of the node started with the parameter ``name`` set to ``value``."""
    import rclpy
    from rclpy.parameter import Parameter
    context = rclpy.Context()
    rclpy.init(context=context)
    try:
        node = load_class(lookup(executable))(node_name=f'{name}_check', context=context,
                                             parameter_overrides=[Parameter(name, value=value)])
        try:
            return read(node)
        finally:
            node.destroy_node()
    finally:
        context.try_shutdown()


def test_the_swing_foot_parameter_reaches_the_tracker():
    assert _with_parameter('physics_tracker', 'foot_hz', 6.0, lambda n: n.tracker.config.foot_hz) == 6.0
    assert _declared('physics_tracker')['foot_hz'] == 0.0          # off by default


def test_the_ankle_strategy_parameter_reaches_the_tracker():
    assert _with_parameter('physics_tracker', 'stance_foot', 0.0, lambda n: n.tracker.config.stance_foot) == 0.0
    assert _declared('physics_tracker')['stance_foot'] == 1.0      # on by default
    # its guards
    assert _with_parameter('physics_tracker', 'stance_foot_tilt', 0.3,
                           lambda n: n.tracker.config.stance_foot_tilt) == 0.3
    assert _with_parameter('physics_tracker', 'stance_foot_height', 0.05,
                           lambda n: n.tracker.config.stance_foot_height) == 0.05
    assert _declared('physics_tracker')['stance_foot_tilt'] == 0.45


def test_the_frame_grounding_parameter_reaches_the_estimator():
    assert _with_parameter('motion_estimator', 'ground_band', 0.0, lambda n: n.cfg.ground_band) == 0.0
    assert _declared('motion_estimator')['ground_band'] == 0.1     # on by default


def test_the_mirror_parameter_reaches_the_estimator():
    assert _with_parameter('motion_estimator', 'mirror', 'encoder', lambda n: n.cfg.sampler.mirror) == 'encoder'
    with pytest.raises(ValueError, match='mirror must be one of'):
        _with_parameter('motion_estimator', 'mirror', 'both', lambda n: n.cfg.sampler.mirror)


def test_the_fallback_parameter_reaches_the_estimator():
    assert _with_parameter('motion_estimator', 'fallback', False, lambda n: n.cfg.fallback) is False
    assert _declared('motion_estimator')['fallback'] is True          # on by default
