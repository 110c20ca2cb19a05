"""Shared set-up of the launch_testing tests (full ROS 2 installs only)."""

import os
from pathlib import Path

from physguide_bringup import rosenv

SKIP_REASON = ('launch_testing / launch_ros are not installed (pip mode has no launch); '
               'test/test_run_graph.py checks the same graphs through physguide run')


def prepare_environment() -> None:
    """Loopback-only DDS and a private domain for the launched nodes and the probe."""
    os.environ.setdefault(rosenv.DOMAIN_VAR, str(rosenv.private_domain_id()))
    rosenv.apply_network_defaults()


def launch_dir() -> Path:
    try:
        from ament_index_python.packages import get_package_share_directory
        return Path(get_package_share_directory('physguide_bringup')) / 'launch'
    except Exception:  # noqa: BLE001 - running from the source tree
        return Path(__file__).resolve().parents[1] / 'launch'


def spin_until(node, predicate, timeout: float) -> bool:
    import time

    import rclpy
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        rclpy.spin_once(node, timeout_sec=0.1)
        if predicate():
            return True
    return False
