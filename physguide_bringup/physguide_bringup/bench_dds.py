"""DDS transport benchmark: cross-process latency and loss, shipped profile vs Fast DDS defaults.

``physguide bench dds`` publishes, from one OS process to another over
loopback, COCO-17 keypoints (reliable) and 640x480 rgb8 images (best effort,
as camera drivers publish them) at a fixed rate, once with the shipped
shared-memory + loopback profile and once with Fast DDS's defaults (discovery
range LOCALHOST in both). It prints per case: messages received of sent,
latency from publish to receive (p50, p95, max, ms). Bounded: ``--count``
messages per case at ``--rate`` Hz; nothing leaves loopback.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import time

import numpy as np

from . import rosenv

_ROLE_TIMEOUT_S = 60.0


def _qos(kind: str):
    from rclpy.qos import QoSProfile, ReliabilityPolicy
    rel = ReliabilityPolicy.RELIABLE if kind == 'keypoints' else ReliabilityPolicy.BEST_EFFORT
    return QoSProfile(depth=10, reliability=rel)


def _msg_class(kind: str):
    if kind == 'keypoints':
        from physguide_msgs.msg import Keypoints2D
        return Keypoints2D
    from sensor_msgs.msg import Image
    return Image


def role_sub(kind: str, count: int) -> None:
    import rclpy
    rclpy.init()
    node = rclpy.create_node('physguide_bench_sub')
    got = []

    def on_msg(msg):
        got.append((msg.header.stamp.sec * 10**9 + msg.header.stamp.nanosec, time.time_ns()))
    node.create_subscription(_msg_class(kind), 'physguide_bench', on_msg, _qos(kind))
    print('ready', flush=True)
    deadline = time.monotonic() + _ROLE_TIMEOUT_S
    last = time.monotonic()
    while time.monotonic() < deadline and len(got) < count:
        n = len(got)
        rclpy.spin_once(node, timeout_sec=0.05)
        if len(got) != n:
            last = time.monotonic()
        elif got and time.monotonic() - last > 2.0:
            break
    print(json.dumps(got), flush=True)
    node.destroy_node()
    rclpy.shutdown()


def role_pub(kind: str, count: int, rate: float) -> None:
    import rclpy
    rclpy.init()
    node = rclpy.create_node('physguide_bench_pub')
    cls = _msg_class(kind)
    pub = node.create_publisher(cls, 'physguide_bench', _qos(kind))
    deadline = time.monotonic() + 30
    while pub.get_subscription_count() == 0 and time.monotonic() < deadline:
        time.sleep(0.02)
    time.sleep(0.5)
    msg = cls()
    if kind == 'keypoints':
        msg.layout, msg.x, msg.y, msg.confidence = 'coco17', [1.0] * 17, [2.0] * 17, [0.9] * 17
        msg.image_width, msg.image_height = 640, 480
    else:
        msg.height, msg.width, msg.encoding, msg.step = 480, 640, 'rgb8', 640 * 3
        msg.data = bytes(640 * 480 * 3)
    period = 1.0 / rate
    t0 = time.monotonic()
    for i in range(count):
        delay = t0 + i * period - time.monotonic()
        if delay > 0:
            time.sleep(delay)
        msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(time.time_ns(), 10**9)
        pub.publish(msg)
    time.sleep(0.5)
    node.destroy_node()
    rclpy.shutdown()


def _run_case(kind: str, profile: bool, count: int, rate: float) -> dict:
    env = dict(os.environ)
    env.pop(rosenv.PROFILE_VAR, None)
    rosenv.apply_network_defaults(env)
    env[rosenv.DISCOVERY_RANGE] = 'LOCALHOST'
    if not profile:
        env.pop(rosenv.PROFILE_VAR, None)
    env.setdefault(rosenv.DOMAIN_VAR, str(rosenv.private_domain_id()))
    me = [sys.executable, '-m', 'physguide_bringup.bench_dds']
    sub = subprocess.Popen(me + ['sub', kind, str(count)], env=env, stdout=subprocess.PIPE,
                           text=True)
    assert sub.stdout.readline().strip() == 'ready'
    pub = subprocess.run(me + ['pub', kind, str(count), str(rate)], env=env, timeout=_ROLE_TIMEOUT_S)
    out, _ = sub.communicate(timeout=_ROLE_TIMEOUT_S)
    got = json.loads(out.strip().splitlines()[-1]) if out.strip() else []
    lat = np.array([(r - s) * 1e-6 for s, r in got]) if got else np.array([np.nan])
    return {'message': kind, 'profile': 'physguide (SHM + 127.0.0.1)' if profile else 'Fast DDS defaults',
            'sent': count, 'received': len(got), 'publisher_exit': pub.returncode,
            'latency_ms_p50': float(np.percentile(lat, 50)), 'latency_ms_p95': float(np.percentile(lat, 95)),
            'latency_ms_max': float(np.max(lat))}


def run_bench(count: int = 150, rate: float = 30.0, json_path: str | None = None) -> int:
    rows = []
    for kind in ('keypoints', 'image'):
        for profile in (True, False):
            rows.append(_run_case(kind, profile, count, rate))
            r = rows[-1]
            print(f'{r["message"]:<10} {r["profile"]:<28} received {r["received"]:>4}/{r["sent"]:<4} '
                  f'latency p50 {r["latency_ms_p50"]:7.2f} ms  p95 {r["latency_ms_p95"]:7.2f} ms  '
                  f'max {r["latency_ms_max"]:7.2f} ms', flush=True)
    if json_path:
        with open(json_path, 'w') as f:
            json.dump({'count': count, 'rate_hz': rate, 'results': rows}, f, indent=2)
        print(f'wrote {json_path}')
    return 0


if __name__ == '__main__':
    role, kind, n = sys.argv[1], sys.argv[2], int(sys.argv[3])
    if role == 'sub':
        role_sub(kind, n)
    else:
        role_pub(kind, n, float(sys.argv[4]))
