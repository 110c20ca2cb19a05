"""The ``main()`` of a node executable: one node, spun until Ctrl-C or shutdown (imports rclpy).

Shared by the nodes of physguide_physics and physguide_perception; a node that cannot start is
reported in one line (no traceback) and the process exits 1; a parameter it does not declare or
a value it refuses exits 2 (see :mod:`.params`).
"""

from __future__ import annotations

import sys

from .params import EXIT_BAD_PARAMETER, check_parameters, parameter_error


def spin_node(node_cls, label: str, args=None) -> int:
    """Create ``node_cls()`` and spin it; 0 on a clean stop, 1 when it could not start."""
    import rclpy
    from rclpy.executors import ExternalShutdownException
    try:
        with rclpy.init(args=args):
            try:
                node = node_cls()
                check_parameters(node)
            except Exception as err:  # noqa: BLE001 - one line, no traceback
                bad = parameter_error(err)
                print(f'{label}: failed to start: {bad or err}', file=sys.stderr, flush=True)
                return EXIT_BAD_PARAMETER if bad else 1
            rclpy.spin(node)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    return 0
