"""The command line, one module per command group: each registers its commands, every option has
help text that shows its default, inputs are taken the same way across commands, --version."""

import argparse

import pytest

from helpers import physguide

from physguide_bringup import cli


def _commands(module):
    """(name, parser) of every command (and subcommand) that ``module`` registers."""
    parser = argparse.ArgumentParser(prog='physguide')
    parser.register('action', 'parsers', cli.common.SubParsers)
    sub = parser.add_subparsers()
    module.add_arguments(sub)
    out = []

    def walk(name, p):
        subs = [a for a in p._actions if isinstance(a, argparse._SubParsersAction)]
        if not subs:
            out.append((name, p))
        for s in subs:
            for child, cp in s.choices.items():
                walk(f'{name} {child}'.strip(), cp)
    walk('', parser)
    return out


@pytest.mark.parametrize('module', cli.COMMANDS, ids=lambda m: m.__name__.rsplit('.', 1)[-1])
def test_every_option_has_help_and_shows_its_default(module):
    commands = _commands(module)
    assert commands, f'{module.__name__} registers no command'
    for name, parser in commands:
        assert parser.description or parser.format_help(), name
        text = parser.format_help()
        for action in parser._actions:
            if isinstance(action, argparse._HelpAction):
                continue
            assert action.help, f'physguide {name}: {action.option_strings or action.dest} has no help'
            shown = (action.default is None or action.default is False or not action.option_strings
                     or 'default' in action.help)
            assert shown or f'(default: {action.default})' in text.replace('\n', ' ').replace('  ', ' '), \
                f'physguide {name}: {action.option_strings} does not show its default'
        assert parser.get_default('func') is not None, f'physguide {name} has no command function'


def test_version_and_the_same_input_the_same_way(tmp_path):
    res = physguide('--version')
    assert res.returncode == 0 and res.stdout.startswith('physguide ')
    parser = cli.build_parser()
    a = parser.parse_args(['export', 'run_bag', '--bvh', 'x.bvh'])
    b = parser.parse_args(['export', '--bag', 'run_bag', '--bvh', 'x.bvh'])     # the older form still works
    assert a.bag == 'run_bag' and b.bag_option == 'run_bag'
    assert parser.parse_args(['bag', 'info', 'b']).bag == 'b'
    assert parser.parse_args(['data', 'synth', 'walk', '-o', 'out']).clip == 'walk'
    assert parser.parse_args(['data', 'build', '-o', 'd']).out == 'd'
    missing = physguide('export', '--bvh', str(tmp_path / 'x.bvh'))
    assert missing.returncode == 2 and 'give the recorded run' in missing.stderr


def test_training_extras_are_found_in_the_checkout():
    from physguide_bringup.cli import train
    assert train.TRAIN_REQUIREMENTS.is_file()
    assert 'torch==' in train.TRAIN_REQUIREMENTS.read_text()


def test_camera_choices_are_the_samplers():
    """train and eval offer exactly the camera sets synth knows (the CLI lists them without
    importing synth)."""
    from physguide_physics.synth import CAMERA_CHOICES
    seen = []
    for module in (cli.train, cli.eval_):
        for name, parser in _commands(module):
            for action in parser._actions:
                if '--cameras' in action.option_strings:
                    assert tuple(action.choices) == CAMERA_CHOICES, name
                    assert action.default == 'users'
                    seen.append(name)
    assert sorted(seen) == ['eval', 'train denoiser', 'train encoder']


def test_the_denoiser_architecture_options_show_the_networks_defaults():
    """train denoiser's --width and --dilations say the defaults of models.DenoiserConfig (the CLI
    writes them without importing torch)."""
    pytest.importorskip('torch')
    from physguide_perception.models import DenoiserConfig
    parser = dict(_commands(cli.train))['train denoiser']
    helps = {a.dest: a.help for a in parser._actions}
    assert f'(default {DenoiserConfig.width})' in helps['width']
    assert f"(default {','.join(str(d) for d in DenoiserConfig.dilations)})" in helps['dilations']


@pytest.mark.parametrize('bad', [['--dilations', '1,x'], ['--dilations', '1,0'], ['--width', '4']])
def test_a_bad_denoiser_architecture_is_refused_before_any_work(bad, tmp_path):
    pytest.importorskip('torch')
    res = physguide('train', 'denoiser', '--data', str(tmp_path / 'none'), '--out', str(tmp_path), *bad)
    assert res.returncode == 2, res.stderr
    assert 'need --width >= 8 and --dilations as positive integers' in res.stderr
    assert not any(tmp_path.iterdir())


@pytest.mark.parametrize('command', ['encoder', 'denoiser'])
def test_a_training_window_under_two_frames_is_refused_before_any_work(command, tmp_path):
    pytest.importorskip('torch')
    res = physguide('train', command, '--data', str(tmp_path / 'none'), '--out', str(tmp_path), '--window', '1')
    assert res.returncode == 2, res.stderr
    assert 'need --window >= 2 frames (got 1)' in res.stderr
    assert not any(tmp_path.iterdir())


def test_train_denoiser_refuses_a_rollout_ankle_strategy_outside_the_nodes_range(tmp_path):
    """The rollouts' tracker takes the physics_tracker's stance_foot range, refused before any work."""
    pytest.importorskip('torch')
    res = physguide('train', 'denoiser', '--data', str(tmp_path / 'none'), '--out', str(tmp_path), '--stance-foot', '2.5')
    assert res.returncode == 2, res.stderr
    assert '--stance-foot must be within 0..2, got 2.5' in res.stderr
    assert not any(tmp_path.iterdir())


@pytest.mark.parametrize('option, value', [('--stance-foot', '2.5'), ('--stance-foot-tilt', '-0.1'),
                                           ('--stance-foot-height', '1.5')])
def test_eval_refuses_an_ankle_strategy_setting_outside_the_nodes_range(option, value, tmp_path):
    """eval's ankle strategy options take the physics_tracker parameters' ranges
    (tracker.STANCE_FOOT_RANGES, which the node declares)."""
    from physguide_physics.tracker import STANCE_FOOT_RANGES
    lo, hi = STANCE_FOOT_RANGES[option[2:].replace('-', '_')]
    res = physguide('eval', '--data', str(tmp_path), option, value)
    assert res.returncode == 1, res.stderr
    assert f'{option} must be within {lo:g}..{hi:g}, got {float(value)}' in res.stderr
