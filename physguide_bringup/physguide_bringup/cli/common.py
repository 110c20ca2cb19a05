"""What the command modules share: one-line errors, JSON reports, the help format, groups."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import yaml


class HelpFormatter(argparse.RawDescriptionHelpFormatter):
    """Every option shows its default (unless its help already says it); descriptions keep their lines."""

    def _get_help_string(self, action):
        text = action.help or ''
        if ('default' in text or action.default is None or action.default is False
                or action.default is argparse.SUPPRESS
                or action.option_strings == [] or isinstance(action, argparse._HelpAction)):
            return text
        return f'{text} (default: %(default)s)'


class SubParsers(argparse._SubParsersAction):
    """Subparsers whose commands (and their own subcommands) all use :class:`HelpFormatter`."""

    def add_parser(self, name, **kwargs):
        kwargs.setdefault('formatter_class', HelpFormatter)
        parser = super().add_parser(name, **kwargs)
        parser.register('action', 'parsers', SubParsers)
        return parser


def error(prog: str, msg: str, code: int = 1) -> int:
    """Print ``<prog>: error: <msg>`` on stderr; returns ``code`` (the exit code)."""
    print(f'{prog}: error: {msg}', file=sys.stderr, flush=True)
    return code


def check_stance_option(name: str, value: float) -> None:
    """ValueError (``--stance-foot must be within 0..2, got 2.5``) where an ankle strategy option
    (``name`` one of ``tracker.STANCE_FOOT_RANGES``, the physics_tracker parameters' ranges) is out
    of its range."""
    from physguide_physics.tracker import STANCE_FOOT_RANGES
    lo, hi = STANCE_FOOT_RANGES[name]
    if not lo <= value <= hi:
        raise ValueError(f"--{name.replace('_', '-')} must be within {lo:g}..{hi:g}, got {value}")


def write_json(path: str, obj, label: str) -> None:
    import json
    Path(path).parent.mkdir(parents=True, exist_ok=True)
    with open(path, 'w') as f:
        json.dump(obj, f, indent=1)
    print(f'{label}: {path}')


def parse_override(text: str) -> tuple[str, object]:
    key, sep, value = text.partition('=')
    if not sep:
        raise argparse.ArgumentTypeError(f'expected <node>.<parameter>=<value>, got {text!r}')
    try:
        parsed = yaml.safe_load(value) if value else ''
    except yaml.YAMLError:
        parsed = value
    return key.rstrip(':'), parsed


def log_skip(msg: str) -> None:
    """One line on stderr (a file that was skipped, and why)."""
    print(msg, file=sys.stderr, flush=True)


def data_or_error(path: str, command: str):
    """None when ``path`` holds a built data set, else the exit code (with one line saying what to do)."""
    if not (Path(path) / 'index.json').is_file():
        return error(command, f'{path}/index.json not found: run `physguide data build --out {path}` first')
    return None


def add_group(sub, name: str, help_text: str, description: str, metavar: str):
    """A subcommand that has subcommands of its own (bag, bench, data, train)."""
    parser = sub.add_parser(name, help=help_text, description=description)
    children = parser.add_subparsers(dest=f'{name}_command', metavar=metavar)
    children.required = True
    return children


def default_mocap() -> str | None:
    from physguide_physics.datadir import default_mocap_dir
    d = default_mocap_dir()
    return str(d) if d is not None else None
