"""The ``main()`` of a node executable: one node, spun until Ctrl-C or shutdown (imports rclpy).

Shared by the nodes of physguide_physics and physguide_perception; a node that cannot start is
reported in one line (no traceback) and the process exits 1.
"""

from __future__ import annotations

import sys


def spin_node(node_cls, label: str, args=None) -> int:
    """Create ``node_cls()`` and spin it; 0 on a clean stop, 1 when it could not start."""
    import rclpy
    from rclpy.executors import ExternalShutdownException
    try:
        with rclpy.init(args=args):
            try:
                node = node_cls()
            except Exception as err:  # noqa: BLE001 - one line, no traceback
                print(f'{label}: failed to start: {err}', file=sys.stderr, flush=True)
                return 1
            rclpy.spin(node)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    return 0
