"""``physguide run``: start a graph YAML in one process or one process per node."""

from __future__ import annotations

import sys

from .. import rosenv
from .common import error, parse_override


def cmd_run(args) -> int:
    from ..graph import GraphConfigError, load_graph
    from ..registry import NODES
    from ..runner import EXIT_BAD_CONFIG, run_in_process, run_processes
    if args.list:
        for spec in NODES.values():
            print(f'{spec.executable:<18} {spec.package:<22} {spec.summary}')
        return 0
    if not args.config:
        return error('physguide run', 'give --config <graph.yaml> (or --list)', EXIT_BAD_CONFIG)
    try:
        graph = load_graph(args.config).with_overrides(dict(args.param))
    except GraphConfigError as err:
        return error('physguide run', str(err), EXIT_BAD_CONFIG)
    print(f'[physguide run] graph {graph.name!r}: {len(graph.nodes)} nodes, '
          f'{"one process per node" if args.processes else "one process"}; {rosenv.describe()}',
          file=sys.stderr, flush=True)
    return run_processes(graph) if args.processes else run_in_process(graph, args.threads)


def add_arguments(sub) -> None:
    """Register the run command(s) on the ``physguide`` subparsers."""
    r = sub.add_parser('run', help='start a node graph from a graph YAML file',
                       description='Start the node graph described by a graph YAML (the file the launch '
                                   'files read). Exit 0 on SIGINT/SIGTERM or when the nodes listed in '
                                   'graph.stop_when_finished are done; 1 if a node fails; 2 for a bad file.')
    r.add_argument('--config', '-c', help='graph YAML (see physguide_bringup/config/*.yaml)')
    r.add_argument('--processes', action='store_true',
                   help='run each node in its own OS process (default: one process, multi-threaded executor)')
    r.add_argument('--threads', type=int, default=None,
                   help='executor threads in one-process mode (default: one per node and two more, at least one '
                        'per CPU, so that no node waits for another\'s callbacks)')
    r.add_argument('--param', '-p', action='append', default=[], type=parse_override,
                   metavar='NODE.PARAM=VALUE', help='override a node parameter (YAML value), repeatable')
    r.add_argument('--list', action='store_true', help='list the node executables a graph may use')
    r.set_defaults(func=cmd_run)
