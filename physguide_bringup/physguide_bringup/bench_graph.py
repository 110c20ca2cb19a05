"""``physguide bench graph``: the whole graph over DDS in pip mode, one process per node.

A keypoint bag (default: the shipped sample; ``make bench`` uses a longer synthetic bag of a
test clip) is played through bag_player -> motion_estimator <-> physics_tracker at 30 Hz
(playback rate 1) and as fast as the player goes (``--fast-rate``, default 4, i.e. 120 Hz
offered). A probe node in this process subscribes the input ``keypoints`` and the output
``joint_states`` and records when each arrives (wall clock), matched by stamp. Reported per
case:

* ``frames_in`` / ``frames_out`` and ``dropped`` (inputs without a joint_states message);
* ``sustained_fps``: outputs over the time from the first input to the last output;
* ``latency_ms`` p50 / p95 / max: from an input frame's arrival to its joint_states' arrival
  (both at the probe, so both through DDS), and ``late`` (above ``--late-ms``, default 200);
* ``cpu_percent`` per node process (user + system time over the case's wall time; 100 = one core).

Bounded: one pass over the bag per case; nothing leaves loopback.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

import numpy as np
import yaml

from .demo import SAMPLE, SAMPLE_BODY


def _graph(bag: Path, body: Path, rate: float, extra: dict) -> dict:
    est = {'body': str(body), 'flush_after_s': 0.5, **extra}
    return {
        'graph': {'name': 'bench', 'stop_when_finished': ['bag_player'], 'drain_s': 3.0,
                  'nodes': [{'name': 'physics_tracker', 'executable': 'physics_tracker'},
                            {'name': 'motion_estimator', 'executable': 'motion_estimator',
                             'remappings': {'camera_pose': 'ground_truth/camera_pose'}},
                            {'name': 'bag_player', 'executable': 'bag_player'}]},
        'physics_tracker': {'ros__parameters': {'body': str(body), 'publish_tf': False}},
        'motion_estimator': {'ros__parameters': est},
        'bag_player': {'ros__parameters': {'bag': str(bag), 'rate': float(rate),
                                           'topics': ['/keypoints', '/camera_info', '/ground_truth/camera_pose'],
                                           'wait_for_subscribers': True,
                                           'wait_for_topics': ['/keypoints', '/camera_info'],
                                           'wait_timeout': 30.0, 'start_delay': 1.0}},
    }


def _cpu_seconds(pid: int) -> float:
    try:
        fields = Path(f'/proc/{pid}/stat').read_text().rsplit(')', 1)[1].split()
        return (int(fields[11]) + int(fields[12])) / os.sysconf('SC_CLK_TCK')
    except (OSError, IndexError, ValueError):
        return float('nan')


def _node_pids(parent: int) -> dict[str, int]:
    """Node processes started by ``physguide run --processes`` (pid ``parent``), by node name."""
    out = {}
    for child in Path('/proc').iterdir():
        if not child.name.isdigit():
            continue
        try:
            stat = (child / 'stat').read_text().rsplit(')', 1)[1].split()
            if int(stat[1]) != parent:
                continue
            cmd = (child / 'cmdline').read_bytes().split(b'\0')
        except OSError:
            continue
        args = [a.decode(errors='replace') for a in cmd]
        if 'physguide_bringup.node_launcher' in args:
            name = next((a.split(':=', 1)[1] for a in args if a.startswith('__node:=')), args[-1])
            out[name] = int(child.name)
    return out


class _Probe:
    def __init__(self):
        import rclpy
        from rclpy.qos import QoSProfile, ReliabilityPolicy
        from sensor_msgs.msg import JointState

        from physguide_msgs.msg import Keypoints2D
        self._rclpy = rclpy
        self.context = rclpy.Context()
        rclpy.init(context=self.context)
        self.node = rclpy.create_node('physguide_bench_probe', context=self.context)
        qos = QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE)
        self.inputs: dict[int, float] = {}
        self.outputs: dict[int, float] = {}
        self.node.create_subscription(Keypoints2D, 'keypoints', lambda m: self._got(self.inputs, m), qos)
        self.node.create_subscription(JointState, 'joint_states', lambda m: self._got(self.outputs, m), qos)
        self.executor = rclpy.executors.SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)
        self._stop = threading.Event()
        self.thread = threading.Thread(target=self._spin, daemon=True)
        self.thread.start()

    def _got(self, table, msg):
        table.setdefault(msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec, time.monotonic())

    def _spin(self):
        while not self._stop.is_set():
            self.executor.spin_once(timeout_sec=0.05)

    def reset(self):
        self.inputs, self.outputs = {}, {}

    def close(self):
        self._stop.set()
        self.thread.join(timeout=5)
        self.node.destroy_node()
        self._rclpy.shutdown(context=self.context)


def run_case(probe: _Probe, bag: Path, body: Path, rate: float, late_ms: float, extra: dict) -> dict:
    probe.reset()
    with tempfile.TemporaryDirectory(prefix='physguide-bench-') as tmp:
        cfg = Path(tmp) / 'graph.yaml'
        cfg.write_text(yaml.safe_dump(_graph(bag, body, rate, extra)))
        proc = subprocess.Popen([sys.executable, '-m', 'physguide_bringup.cli', 'run', '-c', str(cfg), '--processes'],
                                stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
        pids, cpu0, t0 = {}, {}, None
        while proc.poll() is None:
            if not pids:
                found = _node_pids(proc.pid)
                if len(found) == 3:
                    pids = found
                    cpu0 = {n: _cpu_seconds(p) for n, p in pids.items()}
                    t0 = time.monotonic()
            if pids and probe.inputs:
                cpu1 = {n: _cpu_seconds(p) for n, p in pids.items()}
                t1 = time.monotonic()
            time.sleep(0.1)
        err = proc.stderr.read()
        if proc.returncode != 0:
            raise RuntimeError(f'physguide run failed ({proc.returncode}): {err.strip().splitlines()[-3:]}')
    ins, outs = probe.inputs, probe.outputs
    lat = np.array([(outs[s] - ins[s]) * 1000.0 for s in ins if s in outs])
    first_in = min(ins.values()) if ins else 0.0
    last_out = max(outs.values()) if outs else 0.0
    cpu = {}
    if pids and t0 is not None:
        wall = max(t1 - t0, 1e-9)
        cpu = {n: round(100.0 * (cpu1[n] - cpu0[n]) / wall, 1) for n in pids}
    return {'rate': rate, 'offered_hz': 30.0 * rate, 'frames_in': len(ins), 'frames_out': len(outs),
            'dropped': int(sum(1 for s in ins if s not in outs)),
            'sustained_fps': round(len(outs) / max(last_out - first_in, 1e-9), 1),
            'latency_ms': {'p50': round(float(np.percentile(lat, 50)), 1) if lat.size else None,
                           'p95': round(float(np.percentile(lat, 95)), 1) if lat.size else None,
                           'max': round(float(lat.max()), 1) if lat.size else None},
            'late': int((lat > late_ms).sum()), 'cpu_percent': cpu}


def run_bench(bag: str | Path | None = None, body: str | Path | None = None, fast_rate: float = 4.0,
              late_ms: float = 200.0, json_path: str | None = None, extra: dict | None = None) -> int:
    bag = Path(bag) if bag else SAMPLE
    body = Path(body) if body else SAMPLE_BODY
    probe = _Probe()
    results = {'bag': str(bag), 'estimator': extra or {}, 'cases': {}}
    try:
        for name, rate in (('30hz', 1.0), ('fast', fast_rate)):
            r = run_case(probe, bag, body, rate, late_ms, extra or {})
            results['cases'][name] = r
            lat = r['latency_ms']
            print(f'{name:>5}: offered {r["offered_hz"]:.0f} Hz, {r["frames_out"]}/{r["frames_in"]} frames out, '
                  f'sustained {r["sustained_fps"]:.1f} fps, latency p50 {lat["p50"]} ms p95 {lat["p95"]} ms '
                  f'max {lat["max"]} ms, {r["late"]} late (> {late_ms:.0f} ms), dropped {r["dropped"]}; CPU % '
                  + ', '.join(f'{n} {v}' for n, v in sorted(r['cpu_percent'].items())), flush=True)
    finally:
        probe.close()
    if json_path:
        Path(json_path).parent.mkdir(parents=True, exist_ok=True)
        Path(json_path).write_text(json.dumps(results, indent=1))
        print(f'wrote: {json_path}')
    return 0
