"""bag_player: publish a rosbag2 bag's messages with their original stamps, and /clock.

Messages are republished as the recorded bytes, so every field (header stamps
included) is what was recorded. Timing follows the bag's recording times,
scaled by ``rate``. /clock carries the bag time of the message being played.

Paced playback (``pace_topic``): for offline input that a graph must not drop, the player lets
at most ``max_in_flight`` messages of ``pace_source`` (for example ``/image``) wait for their
answer on ``pace_topic`` (a physguide_msgs/TrackingStatus topic, for example
``/keypoints/detector_status``, one answer per message): playback then runs at ``rate`` or as
fast as the graph answers, whichever is slower, and no message of ``pace_source`` overflows a
queue. An answer that does not come within ``pace_timeout_s`` is logged and playback goes on.
"""

from __future__ import annotations

import threading
import time

from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rosgraph_msgs.msg import Clock

from physguide_physics.node_runtime import CheckedParameters, run_node

from ..bagio import BagError, bag_summary, read_messages
from ..msgtypes import message_class


class BagPlayerNode(CheckedParameters, Node):
    """Plays one bag; sets :attr:`finished` when done (never, with ``loop``)."""

    def __init__(self, *, node_name: str = 'bag_player', **kwargs):
        super().__init__(node_name, **kwargs)
        self._stopping = threading.Event()      # set when the node is being destroyed
        self.finished = threading.Event()
        self.exit_code = 0
        d = self.declare_parameter
        d('bag', '', ParameterDescriptor(
            description='rosbag2 bag directory to play (MCAP or sqlite3)', read_only=True))
        d('rate', 1.0, ParameterDescriptor(
            description='playback speed factor (2.0 = twice as fast)',
            floating_point_range=[FloatingPointRange(from_value=0.01, to_value=1000.0)]))
        d('loop', False, ParameterDescriptor(description='start over at the end of the bag'))
        d('start_offset', 0.0, ParameterDescriptor(
            description='seconds of the bag to skip at the start',
            floating_point_range=[FloatingPointRange(from_value=0.0, to_value=1e9)]))
        d('topics', [''], ParameterDescriptor(
            description='topics to play; [""] or empty plays all', read_only=True))
        d('publish_clock', True, ParameterDescriptor(description='publish bag time on /clock'))
        d('qos_depth', 100, ParameterDescriptor(description='publisher history depth', read_only=True))
        d('wait_for_subscribers', False, ParameterDescriptor(
            description='before playing, wait until each topic of wait_for_topics has a subscriber'))
        d('wait_for_topics', [''], ParameterDescriptor(
            description='topics wait_for_subscribers waits for (played ones: a matched subscription; others, such as a '
                        'graph\'s outputs a recorder takes: a subscriber in the graph); [""] or empty: every played topic',
            read_only=True))
        d('wait_timeout', 10.0, ParameterDescriptor(
            description='seconds to wait for subscribers before playing anyway'))
        d('start_delay', 0.0, ParameterDescriptor(description='seconds to wait before playing'))
        d('pace_topic', '', ParameterDescriptor(
            description='TrackingStatus topic that answers each pace_source message ("": no pacing)', read_only=True))
        d('pace_source', '/image', ParameterDescriptor(description='the played topic that pace_topic answers',
                                                      read_only=True))
        d('max_in_flight', 2, ParameterDescriptor(
            description='pace_source messages without an answer at most', read_only=True,
            integer_range=[IntegerRange(from_value=1, to_value=10000)]))
        d('pace_timeout_s', 10.0, ParameterDescriptor(
            description='wait this long for an answer, then play on (and say so)', read_only=True))

        self.bag = self.get_parameter('bag').value
        if not self.bag:
            raise BagError('parameter "bag" is empty: give the bag directory to play')
        topics = [t for t in self.get_parameter('topics').value if t]
        info = bag_summary(self.bag)       # metadata and index only; damage inside shows while playing
        if topics:
            missing = sorted(set(topics) - {t.name for t in info.topics})
            if missing:
                raise BagError(f'{self.bag}: topics not in the bag: {", ".join(missing)}')
        self._topics = topics or [t.name for t in info.topics]
        self._info = info
        depth = int(self.get_parameter('qos_depth').value)
        qos = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=depth,
                         reliability=ReliabilityPolicy.RELIABLE,
                         durability=DurabilityPolicy.VOLATILE)
        self._pubs = {}
        for t in info.topics:
            if t.name in self._topics:
                self._pubs[t.name] = self.create_publisher(message_class(t.msgtype), t.name, qos)
        self._clock_pub = (self.create_publisher(Clock, '/clock', 10)
                           if self.get_parameter('publish_clock').value else None)
        self.played = 0
        self._pace_topic = self.get_parameter('pace_topic').value
        self._pace_source = self.resolve_topic_name(self.get_parameter('pace_source').value)
        self._max_in_flight = int(self.get_parameter('max_in_flight').value)
        self._pace_timeout = float(self.get_parameter('pace_timeout_s').value)
        self._sent = self._answered = 0
        self._answer = threading.Condition()
        if self._pace_topic:
            if self._pace_source not in self._pubs:
                raise BagError(f'pace_source {self._pace_source} is not a played topic ({", ".join(self._pubs)})')
            from physguide_msgs.msg import TrackingStatus
            answers = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=max(100, 4 * self._max_in_flight),
                                 reliability=ReliabilityPolicy.RELIABLE)
            self.create_subscription(TrackingStatus, self._pace_topic, self._on_answer, answers)
        self.get_logger().info(
            f'playing {self.bag}: {info.message_count} messages, {info.duration_s:.2f} s, '
            f'{len(self._pubs)} topics, rate {self.get_parameter("rate").value}')
        self._thread = threading.Thread(target=self._play_guarded, name='bag_player', daemon=True)
        self._thread.start()

    def _on_answer(self, _msg) -> None:
        with self._answer:
            self._answered += 1
            self._answer.notify_all()

    def _wait_for_room(self) -> None:
        """Paced playback: block until fewer than max_in_flight pace_source messages are unanswered."""
        with self._answer:
            ok = self._answer.wait_for(lambda: self._sent - self._answered < self._max_in_flight
                                       or self._stopping.is_set(), timeout=self._pace_timeout)
            if not ok:
                self.get_logger().warning(f'no answer on {self._pace_topic} within {self._pace_timeout:g} s '
                                          f'({self._sent - self._answered} messages of {self._pace_source} '
                                          'unanswered); playing on')
                self._answered = self._sent - self._max_in_flight + 1

    def _wait_for_subscribers(self) -> None:
        deadline = time.monotonic() + float(self.get_parameter('wait_timeout').value)
        names = {self.resolve_topic_name(t) for t in self.get_parameter('wait_for_topics').value if t}
        pubs = {n: p for n, p in self._pubs.items() if not names or n in names}
        others = sorted(names - set(self._pubs))   # not played: e.g. a graph's outputs, which a recorder takes

        def subscribed(name):
            # a topic we play: a subscription matched with our publisher; any other: one in the graph
            return (pubs[name].get_subscription_count() if name in pubs else self.count_subscribers(name)) > 0
        lonely = []
        while time.monotonic() < deadline and self.context.ok():
            lonely = [n for n in [*pubs, *others] if not subscribed(n)]
            if not lonely:
                return
            time.sleep(0.05)
        self.get_logger().warning(f'no subscriber on {", ".join(lonely)} after waiting; playing anyway')

    def _play_guarded(self) -> None:
        try:
            if self.get_parameter('wait_for_subscribers').value:
                self._wait_for_subscribers()
            time.sleep(float(self.get_parameter('start_delay').value))
            while self.context.ok():
                self._play_once()
                if not self.get_parameter('loop').value:
                    break
            self.get_logger().info(f'finished: {self.played} messages published')
        except BagError as err:
            self.get_logger().error(f'playback stopped: {err}')
            self.exit_code = 1
        except Exception as err:  # noqa: BLE001 - a context shut down mid-publish, etc.
            # a stop (Ctrl-C, the graph ending) while publishing invalidates the publishers: that is
            # a normal end, not an error
            if self.context.ok() and not self._stopping.is_set():
                self.get_logger().error(f'playback stopped: {err!r}')
                self.exit_code = 1
        finally:
            self.finished.set()

    def destroy_node(self) -> None:
        self._stopping.set()
        with self._answer:
            self._answer.notify_all()
        super().destroy_node()

    def _play_once(self) -> None:
        offset = float(self.get_parameter('start_offset').value)
        wall0 = bag0 = None
        for msg in read_messages(self.bag, self._topics, offset):
            if not self.context.ok() or self._stopping.is_set():
                return
            rate = float(self.get_parameter('rate').value)
            if wall0 is None:
                wall0, bag0 = time.monotonic(), msg.log_time_ns
            due = wall0 + (msg.log_time_ns - bag0) * 1e-9 / rate
            delay = due - time.monotonic()
            if delay > 0:
                time.sleep(delay)
            paced = self._pace_topic and msg.topic == self._pace_source
            if paced:
                self._wait_for_room()
            if self._clock_pub is not None:
                clock = Clock()
                clock.clock.sec, clock.clock.nanosec = divmod(msg.log_time_ns, 1_000_000_000)
                self._clock_pub.publish(clock)
            if paced:
                with self._answer:
                    self._sent += 1
            self._pubs[msg.topic].publish(msg.data)
            self.played += 1


def main(args=None) -> int:
    return run_node(BagPlayerNode, args, label='bag_player: failed to start')


if __name__ == '__main__':
    raise SystemExit(main())
