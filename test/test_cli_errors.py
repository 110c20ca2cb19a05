"""Bad input to the command line gives a clear one-line error and a non-zero exit, never a traceback."""

import pytest

from helpers import physguide

from physguide_bringup.sample import write_sample_bag


@pytest.fixture()
def bags(tmp_path):
    good = tmp_path / 'good'
    write_sample_bag(good, frames=100)
    mcap = next(good.glob('*.mcap')).read_bytes()
    made = {}
    for name, mutate in {
        'truncated': lambda d: d[: len(d) // 2],
        'garbage': lambda d: bytes(range(256)) * 20,
        'cut_end': lambda d: d[:-40],
    }.items():
        bag = tmp_path / name
        bag.mkdir()
        (bag / 'metadata.yaml').write_text((good / 'metadata.yaml').read_text())
        (bag / 'good.mcap').write_bytes(mutate(mcap))
        made[name] = bag
    (tmp_path / 'no_metadata').mkdir()
    made['no_metadata'] = tmp_path / 'no_metadata'
    bad_meta = tmp_path / 'bad_metadata'
    bad_meta.mkdir()
    (bad_meta / 'metadata.yaml').write_text('rosbag2_bagfile_information: [unclosed\n')
    made['bad_metadata'] = bad_meta
    made['missing'] = tmp_path / 'missing'
    return made


@pytest.mark.parametrize('kind', ['truncated', 'garbage', 'cut_end', 'no_metadata', 'bad_metadata', 'missing'])
@pytest.mark.parametrize('command', ['info', 'play'])
def test_broken_bags_give_a_clear_error(bags, kind, command):
    res = physguide('bag', command, str(bags[kind]), timeout=60)
    assert res.returncode == 1, (res.stdout, res.stderr)
    assert f'physguide bag {command}: error: {bags[kind]}' in res.stderr
    assert 'Traceback' not in res.stderr


def test_record_refuses_existing_output(tmp_path):
    write_sample_bag(tmp_path / 'exists', frames=3)
    res = physguide('bag', 'record', '-o', str(tmp_path / 'exists'), 'keypoints')
    assert res.returncode == 1 and 'already exists' in res.stderr


@pytest.mark.parametrize('text,needle', [
    ('graph:\n  nodes:\n    - executable: [oops\n', 'not valid YAML (line'),
    ('graph:\n  nodes:\n    - executable: warp_drive\n', "unknown node executable 'warp_drive'"),
    ('- just\n- a list\n', 'expected a mapping'),
])
def test_bad_graph_yaml_exits_2(tmp_path, text, needle):
    cfg = tmp_path / 'g.yaml'
    cfg.write_text(text)
    res = physguide('run', '-c', str(cfg))
    assert res.returncode == 2
    assert needle in res.stderr and 'Traceback' not in res.stderr


def test_every_subcommand_has_help():
    for args in (['--help'], ['run', '--help'], ['bag', '--help'], ['bag', 'play', '--help'],
                 ['bag', 'record', '--help'], ['bag', 'info', '--help'], ['demo', '--help'],
                 ['bench', '--help'], ['bench', 'dds', '--help'], ['data', '--help'], ['data', 'build', '--help'],
                 ['data', 'synth', '--help'], ['data', 'show', '--help']):
        res = physguide(*args)
        assert res.returncode == 0, args
        assert 'usage: physguide' in res.stdout


def test_eval_rejects_an_impossible_window():
    res = physguide('eval', '--stride', '6', '--lookahead', '12', '--no-progress', timeout=60)
    assert res.returncode == 1, (res.stdout, res.stderr)
    assert 'must not exceed the window' in res.stderr
    assert 'Traceback' not in res.stderr


def test_eval_rejects_an_impossible_keypoint_threshold():
    res = physguide('eval', '--min-keypoints', '18', '--no-progress', timeout=60)
    assert res.returncode == 1, (res.stdout, res.stderr)
    assert 'min_keypoints (18) must be within 1..17' in res.stderr
    assert 'Traceback' not in res.stderr
