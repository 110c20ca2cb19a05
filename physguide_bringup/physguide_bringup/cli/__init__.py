"""The ``physguide`` command line: one module per command group, each with its options, help
text and exit codes (``add_arguments(subparsers)`` and its ``cmd_*`` functions); this module
only builds the parser and dispatches.

    physguide run -c graph.yaml [--processes] [-p node.param=value ...]     (run.py)
    physguide bag play | record | info | from-video ...                      (bag.py)
    physguide data build | synth | show ...                                  (data.py)
    physguide train encoder | denoiser | export ...                          (train.py)
    physguide eval [--split test | --mocap DIR] ...                          (eval.py)
    physguide export <bag> [--bvh out.bvh] [--robot-csv out.csv]            (export.py)
    physguide bench dds | tracker | retarget | graph | soak ...              (bench.py)
    physguide demo [--out DIR]                                               (demo.py)

Every command has ``--help`` (options with their defaults); ``physguide --version``. ROS
processes started from here use the loopback-only networking defaults of
:mod:`physguide_bringup.rosenv`.
"""

from __future__ import annotations

import argparse
import sys

from .. import rosenv
from . import bag, bench, data, demo, eval as eval_, export, run, train, video
from .common import HelpFormatter, SubParsers

#: command modules in the order of ``physguide --help``
COMMANDS = (run, bag, data, train, eval_, export, bench, demo, video)


def version() -> str:
    from importlib.metadata import PackageNotFoundError
    from importlib.metadata import version as dist_version
    try:
        return dist_version('physguide_bringup')
    except PackageNotFoundError:
        return 'unknown (not installed)'


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog='physguide', formatter_class=HelpFormatter,
        description='physguide: physically plausible 3D human motion from 2D keypoints, as ROS 2 nodes.')
    p.register('action', 'parsers', SubParsers)
    p.add_argument('--version', action='version', version=f'physguide {version()}')
    sub = p.add_subparsers(dest='command', metavar='<command>')
    sub.required = True
    for module in COMMANDS:
        module.add_arguments(sub)
    return p


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    rosenv.apply_network_defaults()
    try:
        code = int(args.func(args) or 0)
        sys.stdout.flush()
        return code
    except KeyboardInterrupt:
        return 0
    except BrokenPipeError:
        # the reader of our output went away (`physguide bag info X | head -1`): end quietly
        import os
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
        return 0
