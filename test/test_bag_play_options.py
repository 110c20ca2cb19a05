"""`physguide bag play` options over real DDS: --start-offset, --rate, /clock, --loop."""

import json
import subprocess
import sys

from helpers import physguide, start_physguide, stop

from physguide_bringup.sample import FPS, write_sample_bag

PROBE = '''
import json, sys, time, rclpy
from rclpy.qos import QoSProfile, ReliabilityPolicy
from physguide_msgs.msg import Keypoints2D
from sensor_msgs.msg import CameraInfo
from rosgraph_msgs.msg import Clock
want, limit = int(sys.argv[1]), float(sys.argv[2])
rclpy.init()
node = rclpy.create_node('play_probe')
qos = QoSProfile(depth=500, reliability=ReliabilityPolicy.RELIABLE)
kp, clock, recv = [], [], []
def on_kp(m):
    kp.append(m.header.stamp.sec * 10**9 + m.header.stamp.nanosec)
    recv.append(time.monotonic())
node.create_subscription(Keypoints2D, 'keypoints', on_kp, qos)
node.create_subscription(CameraInfo, 'camera_info', lambda m: None, qos)
node.create_subscription(Clock, '/clock', lambda m: clock.append(m.clock.sec * 10**9 + m.clock.nanosec), 100)
print('ready', flush=True)
deadline = time.monotonic() + limit
while time.monotonic() < deadline and len(kp) < want:
    rclpy.spin_once(node, timeout_sec=0.05)
end = time.monotonic() + 0.5
while time.monotonic() < end:
    rclpy.spin_once(node, timeout_sec=0.05)
print(json.dumps({'kp': kp, 'clock': clock, 'recv': recv}), flush=True)
'''


def _probe(want, limit):
    proc = subprocess.Popen([sys.executable, '-c', PROBE, str(want), str(limit)], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)
    assert proc.stdout.readline().strip() == 'ready'
    return proc


def _result(proc):
    out, err = proc.communicate(timeout=90)
    assert proc.returncode == 0, err
    return json.loads(out.strip().splitlines()[-1])


def test_offset_rate_and_clock(tmp_path):
    write_sample_bag(tmp_path / 'bag', frames=120, start_s=1000)
    probe = _probe(60, 60)
    res = physguide('bag', 'play', str(tmp_path / 'bag'), '--start-offset', '2', '--rate', '3',
                    '--wait-for-subscribers', timeout=90)
    assert res.returncode == 0, res.stderr
    got = _result(probe)
    start_ns = 1000 * 10**9
    # frames 60..119: the sample's stamps equal its recording times except the faulty ones
    assert len(got['kp']) == 60
    assert min(got['kp']) >= start_ns + 2 * 10**9 - 10**8
    span = got['recv'][-1] - got['recv'][0]
    assert 59 / FPS / 3 * 0.6 < span < 59 / FPS / 3 * 2.0, span     # about 0.66 s at rate 3
    assert got['clock'], 'no /clock messages'
    assert all(b >= a for a, b in zip(got['clock'], got['clock'][1:]))
    assert got['clock'][0] >= start_ns + 2 * 10**9 and got['clock'][-1] <= start_ns + 4 * 10**9


def test_loop_replays_until_stopped(tmp_path):
    write_sample_bag(tmp_path / 'bag', frames=10, start_s=1000)
    probe = _probe(35, 60)
    player = start_physguide('bag', 'play', str(tmp_path / 'bag'), '--loop', '--rate', '10',
                             '--wait-for-subscribers')
    try:
        got = _result(probe)
    finally:
        code, _, err = stop(player)
    assert code == 0, err
    assert len(got['kp']) >= 35                       # more than three passes over 10 frames
    first = got['kp'][:10]
    assert got['kp'][10:20] == first and got['kp'][20:30] == first
