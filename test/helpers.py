"""Helpers for the integration tests: run physguide's real commands as OS processes."""

from __future__ import annotations

import json
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
CONFIG = ROOT / 'physguide_bringup' / 'config'


def physguide(*args: str, timeout: float = 120.0, **kw) -> subprocess.CompletedProcess:
    """Run ``physguide <args>`` to completion; returns the completed process (text output)."""
    return subprocess.run([sys.executable, '-m', 'physguide_bringup.cli', *args],
                          capture_output=True, text=True, timeout=timeout, cwd=kw.pop('cwd', ROOT), **kw)


def start_physguide(*args: str, **kw) -> subprocess.Popen:
    """Start ``physguide <args>`` in the background (stdout/stderr captured)."""
    return subprocess.Popen([sys.executable, '-m', 'physguide_bringup.cli', *args],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            cwd=kw.pop('cwd', ROOT), **kw)


def stop(proc: subprocess.Popen, sig=signal.SIGINT, timeout: float = 30.0) -> tuple[int, str, str]:
    """Send ``sig`` and wait; returns (exit code, stdout, stderr)."""
    if proc.poll() is None:
        proc.send_signal(sig)
    try:
        out, err = proc.communicate(timeout=timeout)
    except subprocess.TimeoutExpired:
        proc.kill()
        out, err = proc.communicate()
        raise AssertionError(f'process {proc.args} did not stop within {timeout} s:\n{err}')
    return proc.returncode, out, err


def run_python(code: str, timeout: float = 60.0, **kw) -> subprocess.CompletedProcess:
    """Run a Python snippet in a fresh interpreter of this venv."""
    return subprocess.run([sys.executable, '-c', textwrap.dedent(code)], capture_output=True,
                          text=True, timeout=timeout, **kw)


_WAIT_GRAPH = '''
import sys, time, rclpy
rclpy.init()
node = rclpy.create_node('physguide_test_probe')
kind, args = sys.argv[1], sys.argv[2:]


def missing():
    if kind == 'nodes':                 # args: node names
        seen = {n for n, _ in node.get_node_names_and_namespaces()}
        return sorted(set(args) - seen)
    who, topics = args[0], args[1:]     # args: a node, then topics it must subscribe to
    return [t for t in topics if who not in {i.node_name for i in node.get_subscriptions_info_by_topic(t)}]


deadline = time.monotonic() + 30
left = args
while time.monotonic() < deadline:
    rclpy.spin_once(node, timeout_sec=0.1)
    left = missing()
    if not left:
        print('ok')
        break
else:
    print('missing', left)
node.destroy_node()
rclpy.shutdown()
'''


def _wait_graph(kind: str, *args: str) -> subprocess.CompletedProcess:
    """Poll the ROS graph from a separate probe process until ``kind`` ('nodes' or
    'subscriptions') is satisfied; stdout says ``ok`` or what is missing after 30 s."""
    return subprocess.run([sys.executable, '-c', _WAIT_GRAPH, kind, *args], capture_output=True,
                          text=True, timeout=60)


def wait_for_nodes(*names: str) -> None:
    """Block until nodes with these names are visible on the ROS graph."""
    res = _wait_graph('nodes', *names)
    assert res.stdout.strip() == 'ok', f'nodes not seen: {res.stdout} {res.stderr[-2000:]}'


def wait_for_subscriptions(node: str, *topics: str) -> None:
    """Block until ``node`` subscribes to every one of ``topics`` (a recorder that subscribes once
    it sees a publisher has to be listening before a test publishes)."""
    res = _wait_graph('subscriptions', node, *topics)
    assert res.stdout.strip() == 'ok', f'{node} does not subscribe: {res.stdout} {res.stderr[-2000:]}'


def wait_until(pred, timeout: float = 30.0, period: float = 0.1) -> bool:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if pred():
            return True
        time.sleep(period)
    return False


_PUBLISH_KEYPOINTS = '''
import json, sys, time, rclpy
from rclpy.qos import QoSProfile, ReliabilityPolicy
from physguide_bringup.msgtypes import message_class
from physguide_msgs.msg import Keypoints2D
n, topic, answers = int(sys.argv[1]), sys.argv[2], json.loads(sys.argv[3])
rclpy.init()
node = rclpy.create_node('physguide_test_keypoints')
qos = QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE)
counts = {t: 0 for t in answers}

def counter(t):
    def cb(_msg):
        counts[t] += 1
    return cb
subs = [node.create_subscription(message_class(mt), t, counter(t), qos) for t, mt in answers.items()]
pub = node.create_publisher(Keypoints2D, topic, qos)
deadline = time.monotonic() + 30
# the answers' publishers matched before the first frame, or their first answers are missed
while time.monotonic() < deadline and (pub.get_subscription_count() == 0
                                       or any(s.get_publisher_count() == 0 for s in subs)):
    rclpy.spin_once(node, timeout_sec=0.05)
for i in range(n):
    m = Keypoints2D(layout='coco17', person_id=0, image_width=640, image_height=480)
    m.header.stamp.sec = 100 + i
    m.x = [300.0 + k for k in range(17)]
    m.y = [200.0 + 5 * k for k in range(17)]
    m.confidence = [0.9] * 17
    pub.publish(m)
    rclpy.spin_once(node, timeout_sec=0.02)
end = time.monotonic() + (60 if answers else 0.5)
while time.monotonic() < end and not (answers and all(c >= n for c in counts.values())):
    rclpy.spin_once(node, timeout_sec=0.05)
print('published', n, 'answers', json.dumps(counts))
'''


def publish_keypoints(n: int, topic: str = 'keypoints', answers: dict | None = None) -> dict:
    """Publish ``n`` valid COCO-17 frames (stamps 100, 101, ... s) from a separate process.
    ``answers`` ({topic: pkg/msg/Type}): also wait (up to 60 s) until each of these topics has
    carried ``n`` messages, so that a graph has answered every frame; returns their counts."""
    res = subprocess.run([sys.executable, '-c', _PUBLISH_KEYPOINTS, str(n), topic, json.dumps(answers or {})],
                         capture_output=True, text=True, timeout=120)
    assert res.returncode == 0 and f'published {n}' in res.stdout, res.stderr[-2000:]
    return json.loads(res.stdout.split('answers', 1)[1])


_FEED_AND_COUNT = '''
import collections, json, sys, time
import rclpy
from rclpy.qos import QoSProfile, ReliabilityPolicy
from rclpy.serialization import deserialize_message
from physguide_bringup.bagio import read_messages
from physguide_bringup.msgtypes import message_class

spec = json.loads(sys.argv[1])
rclpy.init()
node = rclpy.create_node('physguide_test_feeder')
qos = QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE)
counts, stamps, reasons = collections.Counter(), collections.defaultdict(set), collections.defaultdict(collections.Counter)

def on(topic):
    def cb(msg):
        counts[topic] += 1
        header = getattr(msg, 'header', None)
        if header is not None:
            stamps[topic].add(header.stamp.sec * 10**9 + header.stamp.nanosec)
        if hasattr(msg, 'reason'):
            reasons[topic][msg.reason] += 1
    return cb

subs = {topic: node.create_subscription(message_class(msgtype), topic, on(topic), qos)
        for topic, msgtype in spec['count'].items()}
msgs = list(read_messages(spec['bag'], list(spec['play'])))
types = {m.topic: m.msgtype for m in msgs}
pubs = {t: node.create_publisher(message_class(types[t]), out, qos) for t, out in spec['play'].items()}
deadline = time.monotonic() + 60
for t, n in spec.get('subscribers', {}).items():
    while pubs[t].get_subscription_count() < n and time.monotonic() < deadline:
        rclpy.spin_once(node, timeout_sec=0.05)
# every output counted must be matched before the first input, or its first message is lost
# (a node answers its first frame at once; a fixed wait was too short on a busy machine)
while any(sub.get_publisher_count() < 1 for sub in subs.values()) and time.monotonic() < deadline:
    rclpy.spin_once(node, timeout_sec=0.05)
# That is this side's match; the publishers' side may come seconds later (a participant that missed
# our first announcements learns of us at a later one). An answer from a publishing node's parameter
# service, whose response reader was created after our subscriptions and is announced after them,
# shows that its participant has learned of our subscriptions.
from rcl_interfaces.srv import ListParameters
def publishing_nodes():
    infos = [i for t in spec['count'] for i in node.get_publishers_info_by_topic(t if t.startswith('/') else '/' + t)]
    return {i.node_namespace.rstrip('/') + '/' + i.node_name for i in infos}


owners = publishing_nodes()
while any('_UNKNOWN_' in o for o in owners) and time.monotonic() < deadline:   # names come after endpoints
    rclpy.spin_once(node, timeout_sec=0.05)
    owners = publishing_nodes()
for owner in sorted(owners):
    client = node.create_client(ListParameters, owner + '/list_parameters')
    answered = False
    while not answered and time.monotonic() < deadline:
        if client.wait_for_service(timeout_sec=0.5):
            future = client.call_async(ListParameters.Request(depth=1))
            rclpy.spin_until_future_complete(node, future, timeout_sec=1.0)
            answered = future.done() and future.result() is not None
            if not answered:
                client.remove_pending_request(future)
    print(f'handshake with {owner}: {"answered" if answered else "no answer"}', file=sys.stderr)
    node.destroy_client(client)
time.sleep(0.2)
period = 1.0 / spec.get('rate_hz', 30.0)
for m in msgs:
    pubs[m.topic].publish(deserialize_message(m.data, message_class(m.msgtype)))
    if m.topic == spec['clock_topic']:
        end = time.monotonic() + period
        while time.monotonic() < end:
            rclpy.spin_once(node, timeout_sec=0.005)
done = spec['done']
deadline = time.monotonic() + spec.get('timeout', 90)
last, quiet = sum(counts.values()), time.monotonic()
while time.monotonic() < deadline:
    rclpy.spin_once(node, timeout_sec=0.1)
    if all(counts[t] >= n for t, n in done.items()) and time.monotonic() - quiet > 2.0:
        break
    if sum(counts.values()) != last:
        last, quiet = sum(counts.values()), time.monotonic()
# which input frames a counted topic lacks (by stamp; 'first' and 'last' 5 positions in the input)
clock = []
for m in msgs:
    if m.topic == spec['clock_topic']:
        h = deserialize_message(m.data, message_class(m.msgtype)).header.stamp
        clock.append(h.sec * 10**9 + h.nanosec)
missing = {}
for t in done:
    if stamps.get(t):
        lost = [k for k, s in enumerate(clock) if s not in stamps[t]]
        if lost:
            missing[t] = {'count': len(lost), 'first': lost[:5], 'last': lost[-5:]}
print(json.dumps({'counts': counts, 'unique_stamps': {t: len(s) for t, s in stamps.items()},
                  'reasons': reasons, 'missing': missing}))
node.destroy_node()
rclpy.shutdown()
'''


def feed_and_count(bag, play: dict, count: dict, done: dict, clock_topic: str, subscribers: dict | None = None,
                   rate_hz: float = 30.0, timeout: float = 90.0) -> dict:
    """From a separate process: publish the bag's ``play`` topics (bag topic -> graph topic) once
    ``subscribers`` (bag topic -> number) are matched and every ``count`` topic has a publisher
    matched and every node publishing one of them has answered a parameter service call (so it
    knows of our subscriptions; at most 60 s of waiting in all), one ``clock_topic`` message per
    1/rate_hz s, and count the messages on ``count`` (topic -> type) until ``done`` (topic -> number)
    is reached and 2 s pass without a message (or ``timeout``). Returns counts, unique stamps and
    the statuses' reasons per topic, and per ``done`` topic the input frames it lacks (``missing``:
    count, first and last positions)."""
    import json
    spec = {'bag': str(bag), 'play': play, 'count': count, 'done': done, 'clock_topic': clock_topic,
            'subscribers': subscribers or {}, 'rate_hz': rate_hz, 'timeout': timeout}
    res = subprocess.run([sys.executable, '-c', _FEED_AND_COUNT, json.dumps(spec)], capture_output=True,
                         text=True, timeout=timeout + 120)
    assert res.returncode == 0, res.stderr[-3000:]
    return json.loads(res.stdout.strip().splitlines()[-1])
