"""Parameters are checked where they are given: an unknown name in a graph YAML or on the
command line, a value outside its declared range and a value of the wrong type exit 2 with a
message that says what is wrong; an integer for a float parameter is accepted."""

import pytest
import yaml

from helpers import physguide, start_physguide, stop, wait_for_nodes

MODES = [pytest.param([], id='one-process'), pytest.param(['--processes'], id='processes')]


def _graph(tmp_path, params, node='keypoints_check'):
    cfg = {'graph': {'name': 'checks', 'nodes': [{'name': node, 'executable': node}]},
           node: {'ros__parameters': params}}
    path = tmp_path / 'g.yaml'
    path.write_text(yaml.safe_dump(cfg))
    return path


@pytest.mark.parametrize('mode', MODES)
def test_a_typo_in_the_yaml_exits_2_naming_the_closest_parameter(tmp_path, mode):
    res = physguide('run', '-c', str(_graph(tmp_path, {'min_keypoint': 6})), *mode, timeout=60)
    assert res.returncode == 2, res.stderr
    assert "no parameter 'min_keypoint' (did you mean 'min_keypoints'?)" in res.stderr
    assert 'Traceback' not in res.stderr


@pytest.mark.parametrize('mode', MODES)
def test_a_typo_on_the_command_line_exits_2(tmp_path, mode):
    res = physguide('run', '-c', str(_graph(tmp_path, {})), *mode, '-p', 'keypoints_check.min_confidenc=0.3',
                    timeout=60)
    assert res.returncode == 2, res.stderr
    assert "'min_confidenc' (did you mean 'min_confidence'?)" in res.stderr


def test_out_of_range_and_wrong_type_exit_2_with_the_reason(tmp_path):
    res = physguide('run', '-c', str(_graph(tmp_path, {'substeps': 0}, node='physics_tracker')), timeout=60)
    assert res.returncode == 2, res.stderr
    assert 'substeps out of range' in res.stderr and 'Min: 1' in res.stderr
    assert 'division' not in res.stderr and 'Traceback' not in res.stderr
    res = physguide('run', '-c', str(_graph(tmp_path, {'min_keypoints': 'four'})), timeout=60)
    assert res.returncode == 2, res.stderr
    assert "expecting type 'INTEGER'" in res.stderr


def test_an_integer_for_a_float_parameter_is_accepted(tmp_path):
    proc = start_physguide('run', '-c', str(_graph(tmp_path, {'min_confidence': 0})),
                           '-p', 'keypoints_check.qos_depth=10')
    try:
        wait_for_nodes('keypoints_check')
    finally:
        code, _, err = stop(proc)
    assert code == 0, err
    assert 'failed to start' not in err
