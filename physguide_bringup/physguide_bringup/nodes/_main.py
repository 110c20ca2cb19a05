"""Standalone entry point shared by this package's node executables."""

from __future__ import annotations

import sys

from physguide_physics.nodes.params import EXIT_BAD_PARAMETER, check_parameters, parameter_error


def run_standalone(node_cls, args=None, label: str | None = None, **node_kwargs) -> int:
    """Spin one node until Ctrl-C / SIGTERM, or until it sets ``node.finished``.

    Returns the process exit code: 0 on a clean stop, 1 when the node could not
    start or reported a failure through ``node.exit_code``.
    """
    import rclpy
    from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor

    code = 0
    try:
        with rclpy.init(args=args):
            try:
                node = node_cls(**node_kwargs)
                check_parameters(node)
            except Exception as err:  # noqa: BLE001 - report any start-up failure in one line
                prefix = label or f'{node_cls.__name__}: failed to start'
                bad = parameter_error(err)
                print(f'{prefix}: {bad or err}', file=sys.stderr, flush=True)
                return EXIT_BAD_PARAMETER if bad else 1
            executor = SingleThreadedExecutor()
            executor.add_node(node)
            finished = getattr(node, 'finished', None)
            try:
                while rclpy.ok() and not (finished is not None and finished.is_set()):
                    executor.spin_once(timeout_sec=0.1)
            finally:
                code = int(getattr(node, 'exit_code', 0) or 0)
                executor.remove_node(node)
                node.destroy_node()
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    return code
