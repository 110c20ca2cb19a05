import pytest

from physguide_bringup.graph import GraphConfigError, load_graph, parse_graph
from physguide_bringup.paths import config_file


def _graph(**extra):
    data = {'graph': {'name': 'g', 'nodes': [{'name': 'check', 'executable': 'keypoints_check'},
                                              {'executable': 'bag_recorder'}]},
            'check': {'ros__parameters': {'min_keypoints': 8}},
            'bag_recorder': {'ros__parameters': {'output': 'x', 'topics': ['a', 'b']}}}
    data.update(extra)
    return data


def test_shipped_configs_are_valid():
    for name in ('graph.yaml', 'replay.yaml', 'camera.yaml'):
        g = load_graph(config_file(name))
        assert g.nodes, name
    replay = load_graph(config_file('replay.yaml'))
    assert replay.stop_when_finished == ('bag_player',)
    assert replay.node('bag_player').package == 'physguide_bringup'


def test_parse_fills_defaults_and_parameters():
    g = parse_graph(_graph())
    assert [e.name for e in g.nodes] == ['check', 'bag_recorder']
    assert g.node('check').package == 'physguide_perception'
    assert g.node('check').parameters == {'min_keypoints': 8}
    assert g.params_file_dict('check') == {'check': {'ros__parameters': {'min_keypoints': 8}}}


def test_overrides_apply_and_reject_unknown_nodes():
    g = parse_graph(_graph()).with_overrides({'check.min_confidence': 0.5})
    assert g.node('check').parameters['min_confidence'] == 0.5
    with pytest.raises(GraphConfigError, match="no node 'nope'"):
        parse_graph(_graph()).with_overrides({'nope.x': 1})


@pytest.mark.parametrize('data,needle', [
    ({'nodes': []}, 'missing the "graph:" block'),
    ({'graph': {'nodes': []}}, 'non-empty list'),
    ({'graph': {'nodes': [{'executable': 'teleporter'}]}}, "unknown node executable 'teleporter'"),
    ({'graph': {'nodes': [{'executable': 'bag_player'}, {'executable': 'bag_player'}]}}, 'duplicate node name'),
    ({'graph': {'nodes': [{'executable': 'bag_player'}]}, 'bag_plyer': {'ros__parameters': {}}},
     'not in the graph: bag_plyer'),
    ({'graph': {'nodes': [{'executable': 'bag_player'}]}, 'bag_player': {'rate': 2}}, 'ros__parameters'),
    ({'graph': {'nodes': [{'executable': 'bag_player', 'package': 'physguide_physics'}]}}, 'belongs to package'),
    ({'graph': {'nodes': [{'executable': 'bag_player'}], 'stop_when_finished': ['x']}}, 'stop_when_finished'),
    ({'graph': {'nodes': [{'executable': 'bag_player'}]},
      'bag_player': {'ros__parameters': {'topics': []}}}, 'empty lists'),
    ({'graph': {'nodes': [{'executable': 'bag_player'}]},
      'bag_player': {'ros__parameters': {'x': {'a': 1}}}}, 'unsupported value'),
])
def test_bad_graphs_say_what_is_wrong(data, needle):
    with pytest.raises(GraphConfigError, match=needle.replace('(', r'\(')):
        parse_graph(data, 'test.yaml')


def test_bad_yaml_reports_line(tmp_path):
    bad = tmp_path / 'bad.yaml'
    bad.write_text('graph:\n  nodes:\n    - name: a\n  executable: [unclosed\n')
    with pytest.raises(GraphConfigError, match=r'not valid YAML \(line \d+'):
        load_graph(bad)
    with pytest.raises(GraphConfigError, match='no such file'):
        load_graph(tmp_path / 'missing.yaml')
