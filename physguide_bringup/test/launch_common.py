"""Shared set-up of the launch_testing tests (full ROS 2 installs only)."""

import os
import time
from pathlib import Path

from physguide_bringup import rosenv

SKIP_REASON = ('launch_testing / launch_ros are not installed (pip mode has no launch); '
               'test/test_shipped_graphs.py checks the same graphs through physguide run')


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


class Probe:
    """A node of the test's own, in a context of its own (created in setUpClass, destroyed in
    tearDownClass even after a failure), that counts what the graph publishes."""

    def __init__(self, name: str):
        import rclpy
        from rclpy.executors import SingleThreadedExecutor
        self.context = rclpy.Context()
        rclpy.init(context=self.context)
        self.node = rclpy.create_node(name, context=self.context)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)
        self.received: dict[str, list] = {}

    def close(self) -> None:
        self.executor.shutdown()
        self.node.destroy_node()
        self.context.try_shutdown()

    def spin_until(self, predicate, timeout: float) -> bool:
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            self.executor.spin_once(timeout_sec=0.05)
            if predicate():
                return True
        return predicate()

    def count(self, topic: str, msg_type) -> list:
        """Keep every message on ``topic`` (reliable, deep queue)."""
        from rclpy.qos import QoSProfile, ReliabilityPolicy
        got = self.received.setdefault(topic, [])
        self.node.create_subscription(msg_type, topic, got.append,
                                      QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE))
        return got

    def nodes_on(self, topic: str, publishers: bool) -> set[str]:
        infos = (self.node.get_publishers_info_by_topic(topic) if publishers
                 else self.node.get_subscriptions_info_by_topic(topic))
        return {i.node_name for i in infos}

    def wait_for_graph(self, subscribers: dict[str, set[str]], publishers: dict[str, set[str]],
                       timeout: float = 60.0) -> str:
        """Wait until the named nodes subscribe to / publish on these topics; '' or what is missing."""
        def missing():
            out = [f'{n} not subscribed to {t}' for t, ns in subscribers.items()
                   for n in sorted(ns - self.nodes_on(t, False))]
            out += [f'{n} not publishing {t}' for t, ns in publishers.items()
                    for n in sorted(ns - self.nodes_on(t, True))]
            return '; '.join(out)
        self.spin_until(lambda: not missing(), timeout)
        return missing()
