"""bag_recorder: record topics to a rosbag2 bag (MCAP by default, sqlite3 on request).

Topics are subscribed as soon as a publisher for them appears (their type is
taken from the graph), with a QoS that matches every publisher: reliable when
all publishers are reliable, best effort otherwise. Messages are written as
the serialized bytes that arrived, stamped with the receive time (the node's
clock, so /clock when ``use_sim_time`` is set). While messages still arrive (one in the last
``RECEIVING_S``) the node counts as busy, so a graph that drains after its input ends keeps
recording an upstream node that is still working through its queue.
"""

from __future__ import annotations

import sys
import threading
import time

from rcl_interfaces.msg import ParameterDescriptor
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

from physguide_physics.node_runtime import CheckedParameters, run_node

from ..bagio import STORAGES, BagError, BagWriter
from ..msgtypes import message_class


#: a message within this many seconds: the recorder is still receiving (busy for the graph's drain)
RECEIVING_S = 3.0


class BagRecorderNode(CheckedParameters, Node):
    """Records the ``topics`` parameter's topics into the ``output`` bag until destroyed."""

    def __init__(self, *, node_name: str = 'bag_recorder', **kwargs):
        super().__init__(node_name, **kwargs)
        self.exit_code = 0
        d = self.declare_parameter
        d('output', '', ParameterDescriptor(description='bag directory to create', read_only=True))
        d('topics', [''], ParameterDescriptor(
            description='topics to record (relative names resolve in the node namespace)',
            read_only=True))
        d('storage', 'mcap', ParameterDescriptor(
            description=f'storage format: {" or ".join(STORAGES)}', read_only=True))
        d('qos_depth', 1000, ParameterDescriptor(description='subscription history depth',
                                                 read_only=True))
        d('max_messages', 0, ParameterDescriptor(
            description='stop after this many messages (0 = no limit); sets finished'))
        output = self.get_parameter('output').value
        if not output:
            raise BagError('parameter "output" is empty: give the bag directory to create')
        wanted = [t for t in self.get_parameter('topics').value if t]
        if not wanted:
            raise BagError('parameter "topics" is empty: list the topics to record')
        self._wanted = {self.resolve_topic_name(t): t for t in wanted}
        self._depth = int(self.get_parameter('qos_depth').value)
        self._max = int(self.get_parameter('max_messages').value)
        self._writer = BagWriter(output, self.get_parameter('storage').value)
        self._lock = threading.Lock()
        self._subs = {}
        self.counts = {name: 0 for name in self._wanted}
        self.finished = threading.Event()
        self._last_message = None        # monotonic time of the last message written
        self._discover()
        self._timer = self.create_timer(0.1, self._discover)
        self.get_logger().info(f'recording {", ".join(sorted(self._wanted))} to {output}')

    def _discover(self) -> None:
        if len(self._subs) == len(self._wanted):
            return
        for name, types in self.get_topic_names_and_types():
            if name not in self._wanted or name in self._subs:
                continue
            if len(types) != 1:
                self.get_logger().error(f'{name} has several types {types}; not recording it')
                continue
            msgtype = types[0]
            try:
                cls = message_class(msgtype)
                with self._lock:
                    self._writer.add_topic(name, msgtype)
            except (ValueError, BagError) as err:
                self.get_logger().error(f'cannot record {name}: {err}')
                self._subs[name] = None
                continue
            infos = self.get_publishers_info_by_topic(name)
            reliable = bool(infos) and all(
                i.qos_profile.reliability == ReliabilityPolicy.RELIABLE for i in infos)
            latched = bool(infos) and all(   # latched topics (robot_description, body): get the last message
                i.qos_profile.durability == DurabilityPolicy.TRANSIENT_LOCAL for i in infos)
            qos = QoSProfile(
                history=HistoryPolicy.KEEP_LAST, depth=self._depth,
                reliability=ReliabilityPolicy.RELIABLE if reliable else ReliabilityPolicy.BEST_EFFORT,
                durability=DurabilityPolicy.TRANSIENT_LOCAL if latched else DurabilityPolicy.VOLATILE)
            self._subs[name] = self.create_subscription(
                cls, name, lambda data, topic=name: self._on_message(topic, data), qos, raw=True)
            self.get_logger().info(f'subscribed {name} [{msgtype}] '
                                   f'({"reliable" if reliable else "best effort"})')

    def _on_message(self, topic: str, data: bytes) -> None:
        with self._lock:
            if self._writer is None or self.finished.is_set():
                return
            self._writer.write(topic, self.get_clock().now().nanoseconds, data)
            self._last_message = time.monotonic()
            self.counts[topic] += 1
            if self._max and self._writer.count >= self._max:
                self.finished.set()

    def busy(self) -> bool:
        """Whether messages are still arriving (one written in the last ``RECEIVING_S``)."""
        last = self._last_message
        return last is not None and time.monotonic() - last < RECEIVING_S

    def pending_frames(self) -> int:
        """1 while messages are still arriving (the graph's drain waits for it), else 0."""
        return int(self.busy())

    def close(self) -> None:
        """Finish the bag (writes its metadata); safe to call twice."""
        with self._lock:
            if self._writer is not None:
                self._writer.close()
                self._writer = None
                total = sum(self.counts.values())
                text = (f'bag closed: {total} messages '
                        + ', '.join(f'{t}={n}' for t, n in sorted(self.counts.items())))
                if self.context.ok():
                    self.get_logger().info(text)
                else:   # after Ctrl-C the context is gone; rosout cannot take the line
                    print(f'[{self.get_name()}] {text}', file=sys.stderr, flush=True)

    def destroy_node(self) -> None:
        self.close()
        super().destroy_node()


def main(args=None) -> int:
    return run_node(BagRecorderNode, args, label='bag_recorder: failed to start')


if __name__ == '__main__':
    raise SystemExit(main())
