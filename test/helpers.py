"""Helpers for the integration tests: run physguide's real commands as OS processes."""

from __future__ import annotations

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


_WAIT_NODES = '''
import sys, time, rclpy
rclpy.init()
node = rclpy.create_node('physguide_test_probe')
want = set(sys.argv[1:])
deadline = time.monotonic() + 30
seen = set()
while time.monotonic() < deadline:
    rclpy.spin_once(node, timeout_sec=0.1)
    seen = {n for n, _ in node.get_node_names_and_namespaces()}
    if want <= seen:
        print('ok')
        break
else:
    print('missing', sorted(want - seen))
node.destroy_node()
rclpy.shutdown()
'''


def wait_for_nodes(*names: str) -> None:
    """Block until nodes with these names are visible on the ROS graph (a separate probe process)."""
    res = subprocess.run([sys.executable, '-c', _WAIT_NODES, *names], capture_output=True,
                         text=True, timeout=60)
    assert res.stdout.strip() == 'ok', f'nodes not seen: {res.stdout} {res.stderr[-2000:]}'


def wait_until(pred, timeout: float = 30.0, period: float = 0.1) -> bool:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if pred():
            return True
        time.sleep(period)
    return False


_PUBLISH_KEYPOINTS = '''
import sys, time, rclpy
from rclpy.qos import QoSProfile, ReliabilityPolicy
from physguide_msgs.msg import Keypoints2D
n, topic = int(sys.argv[1]), sys.argv[2]
rclpy.init()
node = rclpy.create_node('physguide_test_keypoints')
pub = node.create_publisher(Keypoints2D, topic, QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE))
deadline = time.monotonic() + 30
while pub.get_subscription_count() == 0 and time.monotonic() < deadline:
    time.sleep(0.05)
for i in range(n):
    m = Keypoints2D(layout='coco17', person_id=0, image_width=640, image_height=480)
    m.header.stamp.sec = 100 + i
    m.x = [300.0 + k for k in range(17)]
    m.y = [200.0 + 5 * k for k in range(17)]
    m.confidence = [0.9] * 17
    pub.publish(m)
    time.sleep(0.02)
time.sleep(0.5)
print('published', n)
'''


def publish_keypoints(n: int, topic: str = 'keypoints') -> None:
    """Publish ``n`` valid COCO-17 frames (stamps 100, 101, ... s) from a separate process."""
    res = subprocess.run([sys.executable, '-c', _PUBLISH_KEYPOINTS, str(n), topic],
                         capture_output=True, text=True, timeout=60)
    assert res.returncode == 0 and f'published {n}' in res.stdout, res.stderr[-2000:]
