"""``python -m physguide_bringup.node_launcher <executable> [--ros-args ...]``.

Runs one registered node executable by name; the graph runner uses it for
``--processes`` so that it needs no console scripts on PATH.
"""

from __future__ import annotations

import importlib
import sys

from .registry import UnknownExecutableError, lookup


def main(argv: list[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    if not argv or argv[0].startswith('-'):
        print('usage: python -m physguide_bringup.node_launcher <executable> [--ros-args ...]',
              file=sys.stderr)
        return 2
    try:
        spec = lookup(argv[0])
    except UnknownExecutableError as err:
        print(f'node_launcher: {err}', file=sys.stderr)
        return 2
    try:
        module = importlib.import_module(spec.module)
    except KeyboardInterrupt:
        # stopped while still importing (the graph stopped early): nothing started, a clean stop
        print(f'node_launcher: {argv[0]} stopped before it started', file=sys.stderr)
        return 0
    return int(module.main(args=[spec.executable, *argv[1:]]) or 0)


if __name__ == '__main__':
    raise SystemExit(main())
