"""``physguide bench graph``: the whole graph over DDS in pip mode, one process per node.

A keypoint bag (default: the shipped sample; ``make bench`` uses a longer synthetic bag of a
test clip) is played through bag_player -> motion_estimator <-> physics_tracker at 30 Hz
(playback rate 1), as a 60 Hz stream (the same bag with a frame interpolated between each two:
``write_faster_bag``; the estimator resamples it to its 30 Hz) and faster (``--fast-rate``,
default 4, i.e. 120 Hz offered: more frames per second than the graph can estimate); then an image
bag (``--video``, default a generated one: scikit-image's astronaut photograph, panned) through
keypoint_detector -> motion_estimator <-> physics_tracker at 30 Hz, the camera pose from the
estimator's parameters. ``extra`` (``--set``) overrides parameters: ``PARAM`` or
``motion_estimator.PARAM`` the estimator's, ``physics_tracker.PARAM`` the tracker's
(:func:`split_overrides`). A probe node subscribes the input (``keypoints`` or ``image``) and the
output ``joint_states`` and records when each arrives (wall clock), matched by stamp. Reported
per case:

* ``frames_in`` / ``frames_out`` (inputs with a joint_states message, or at 60 Hz a status with a
  pose: the tracker's frames are the 30 Hz ones), ``no_pose`` (inputs the
  estimator reported on ``motion/status`` without a pose, e.g. ``no_person`` while the person is
  out of view) and ``dropped`` (inputs with neither: lost);
* ``sustained_fps``: frames accounted for (a ``motion/status`` message each) that came out while
  the input was flowing, per second of input (first to last input frame); a graph that keeps up
  with 30 Hz input gives about 30 (the last few frames come out after the input ends);
* ``latency_ms`` p50 / p95 / max: from an input frame's arrival to its joint_states' arrival (at
  60 Hz: the inputs on the tracker's 30 Hz frames)
  (both at the probe, so both through DDS), and ``late`` (above ``--late-ms``, default 200);
* ``cpu_percent`` per node process (user + system time over the case's wall time; 100 = one core).

Bounded: one pass over the bag per case; nothing leaves loopback.
"""

from __future__ import annotations

import copy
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


#: the nodes whose parameters ``--set`` may override; a key without a node is the first's
SETTABLE = ('motion_estimator', 'physics_tracker')


def split_overrides(extra: dict) -> dict:
    """``{'PARAM' | 'NODE.PARAM': value}`` -> ``{node: {param: value}}`` for the nodes of
    :data:`SETTABLE` (a key without a node: the estimator's); ValueError for any other node."""
    out = {node: {} for node in SETTABLE}
    for key, value in extra.items():
        node, dot, param = key.rpartition('.')
        node = node if dot else SETTABLE[0]
        if node not in out or not param:
            raise ValueError(f'{key}: only parameters of {" and ".join(SETTABLE)} can be set '
                             f'(PARAM=VALUE for the estimator, NODE.PARAM=VALUE)')
        out[node][param] = value
    return out


def _graph(bag: Path, body: Path | None, rate: float, extra: dict, images: bool) -> dict:
    sets = split_overrides(extra)
    est = {'body': str(body or ''), 'flush_after_s': 0.5, **sets['motion_estimator']}
    nodes = [{'name': 'physics_tracker', 'executable': 'physics_tracker'},
             {'name': 'motion_estimator', 'executable': 'motion_estimator',
              'remappings': {} if images else {'camera_pose': 'ground_truth/camera_pose'}},
             {'name': 'bag_player', 'executable': 'bag_player'}]
    if images:
        nodes.insert(0, {'name': 'keypoint_detector', 'executable': 'keypoint_detector'})
        topics = ['/image', '/camera_info']
    else:
        topics = ['/keypoints', '/camera_info', '/ground_truth/camera_pose']
    return {
        'graph': {'name': 'bench', 'stop_when_finished': ['bag_player'], 'drain_s': 10.0, 'nodes': nodes},
        'physics_tracker': {'ros__parameters': {'body': str(body or ''), 'publish_tf': False,
                                                **sets['physics_tracker']}},
        'motion_estimator': {'ros__parameters': est},
        'bag_player': {'ros__parameters': {'bag': str(bag), 'rate': float(rate), 'topics': topics,
                                           'wait_for_subscribers': True, 'wait_for_topics': topics[:2],
                                           'wait_timeout': 30.0, 'start_delay': 3.0}},
    }


def person_video(path: Path, frames: int = 150, fps: float = 30.0, size: tuple[int, int] = (640, 480)) -> Path:
    """A test video: scikit-image's astronaut photograph, panned a little every frame, on a
    ``size`` (width, height) canvas (the photograph scaled to 0.93 of the height)."""
    import cv2
    from skimage import data
    w, h = size
    side = int(round(0.93 * h))
    img = cv2.resize(cv2.cvtColor(data.astronaut(), cv2.COLOR_RGB2BGR), (side, side), interpolation=cv2.INTER_AREA)
    canvas = np.full((h, w, 3), 40, np.uint8)
    writer = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*'MJPG'), fps, (w, h))
    top = (h - side) // 2
    crop = img[int(0.0625 * side):]
    room = max(w - side, 1)
    for f in range(frames):
        frame = canvas.copy()
        dx = int(0.15 * room + 0.1 * room * np.sin(2 * np.pi * f / frames))
        frame[top:top + crop.shape[0], dx:dx + side] = crop
        writer.write(frame)
    writer.release()
    return path


#: motion/status reasons of a frame that has a pose
POSED = ('ok', 'interpolated', 'tracking_failed')


def write_faster_bag(source: Path, out: Path, factor: int) -> int:
    """``source`` (a keypoint bag) at ``factor`` times its frame rate: between two keypoint frames,
    ``factor - 1`` frames interpolated linearly (confidence: the lower of the two; a frame next to
    one without a detection is a copy of the nearer); the other topics as they are. Returns the
    keypoint frames written."""
    from .bagio import BagWriter, read_messages, typestore
    store = typestore()
    msgs = [(m.topic, m.msgtype, m.log_time_ns, store.deserialize_cdr(m.data, m.msgtype))
            for m in read_messages(source, ['/keypoints', '/camera_info', '/ground_truth/camera_pose'])]
    kps = [m for m in msgs if m[0] == '/keypoints']
    frames = 0
    with BagWriter(out, 'mcap') as bag:
        for topic, msgtype in {(m[0], m[1]) for m in msgs}:
            bag.add_topic(topic, msgtype)
        for topic, msgtype, t, msg in msgs:
            if topic != '/keypoints':
                bag.write(topic, t, store.serialize_cdr(msg, msgtype))
        for (_, msgtype, ta, a), (_, _, tb, b) in zip(kps, kps[1:] + [kps[-1]]):
            ns_a = a.header.stamp.sec * 1_000_000_000 + a.header.stamp.nanosec
            ns_b = b.header.stamp.sec * 1_000_000_000 + b.header.stamp.nanosec
            steps = factor if ns_b > ns_a else 1                   # the last frame: itself only
            for k in range(steps):
                w = k / steps
                msg = copy.deepcopy(a)
                both = len(a.x) == len(b.x) and len(a.x) > 0
                if k and both:
                    msg.x = ((1 - w) * a.x + w * b.x).astype(np.float32)
                    msg.y = ((1 - w) * a.y + w * b.y).astype(np.float32)
                    msg.confidence = np.minimum(a.confidence, b.confidence).astype(np.float32)
                elif k and w > 0.5:
                    msg = copy.deepcopy(b)
                ns = ns_a + (ns_b - ns_a) * k // steps
                msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(ns, 1_000_000_000)
                bag.write('/keypoints', ta + (tb - ta) * k // steps, store.serialize_cdr(msg, msgtype))
                frames += 1
    return frames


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
    def __init__(self, images: bool = False):
        import rclpy
        from rclpy.qos import QoSProfile, ReliabilityPolicy
        from sensor_msgs.msg import Image, JointState

        from physguide_msgs.msg import Keypoints2D, TrackingStatus
        self._rclpy = rclpy
        self.context = rclpy.Context()
        rclpy.init(context=self.context)
        self.node = rclpy.create_node('physguide_bench_probe', context=self.context)
        qos = QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE)
        self.inputs: dict[int, float] = {}
        self.outputs: dict[int, float] = {}
        self.statuses: dict[int, float] = {}
        self.dropped: set[int] = set()               # frames with a dropped status (detector or estimator)
        self.posed: set[int] = set()                 # frames whose status says they have a pose
        if images:
            self.node.create_subscription(TrackingStatus, 'keypoints/detector_status', self._detector_status, qos)
            self.node.create_subscription(Image, 'image', lambda m: self._got(self.inputs, m),
                                          QoSProfile(depth=5, reliability=ReliabilityPolicy.BEST_EFFORT))
        else:
            self.node.create_subscription(Keypoints2D, 'keypoints', lambda m: self._got(self.inputs, m), qos)
        self.node.create_subscription(JointState, 'joint_states', lambda m: self._got(self.outputs, m), qos)
        self.node.create_subscription(TrackingStatus, 'motion/status', self._status, qos)
        self.executor = rclpy.executors.SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)
        self._stop = threading.Event()
        self.thread = threading.Thread(target=self._spin, daemon=True)
        self.thread.start()

    def _status(self, msg):
        self._got(self.statuses, msg)
        if msg.reason in POSED:
            self.posed.add(msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec)
        if msg.reason == 'dropped':
            self.dropped.add(msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec)

    def _detector_status(self, msg):
        if msg.reason == 'dropped':              # the image never reached the detector: its only status
            self._status(msg)

    def _got(self, table, msg):
        table.setdefault(msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec, time.monotonic())

    def _spin(self):
        while not self._stop.is_set():
            self.executor.spin_once(timeout_sec=0.05)

    def reset(self):
        self.inputs, self.outputs, self.statuses, self.dropped, self.posed = {}, {}, {}, set(), set()

    def accounting(self) -> dict:
        """Input frames with joint_states, with only a status (no pose; ``dropped``: of those, the
        frames with a dropped status), and with neither (``no_status``). An input counts when the
        probe saw it or a status stamped with it (a probe subscription can miss a message the
        graph got, the first ones before discovery settles above all)."""
        sts = self.statuses
        # joint_states come at the tracker's 30 Hz frames: at 60 Hz input every other input has
        # them, and the others a pose on motion/kinematic (their status says so)
        outs = set(self.outputs) | self.posed
        ins = set(self.inputs) | set(sts)          # every input frame's status carries its stamp
        return {'frames_in': len(ins), 'frames_out': len(ins & outs),
                # joint_states between the input stamps: the tracker's 30 Hz frames where an input was lost
                'filled_in': len(set(self.outputs) - ins),
                'no_pose': sum(1 for s in ins if s in sts and s not in outs),
                'dropped': sum(1 for s in ins if s in self.dropped and s not in outs),
                'no_status': sum(1 for s in ins if s not in sts and s not in outs)}

    def close(self):
        self._stop.set()
        self.thread.join(timeout=5)
        self.node.destroy_node()
        self._rclpy.shutdown(context=self.context)


def run_case(probe: _Probe, bag: Path, body: Path | None, rate: float, late_ms: float, extra: dict,
             images: bool = False) -> dict:
    probe.reset()
    with tempfile.TemporaryDirectory(prefix='physguide-bench-') as tmp:
        cfg = Path(tmp) / 'graph.yaml'
        cfg.write_text(yaml.safe_dump(_graph(bag, body, rate, extra, images)))
        proc = subprocess.Popen([sys.executable, '-m', 'physguide_bringup.cli', 'run', '-c', str(cfg), '--processes'],
                                stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
        pids, cpu0, cpu1, t0, t1 = {}, {}, {}, None, None
        while proc.poll() is None:
            if not pids:
                found = _node_pids(proc.pid)
                if len(found) == (4 if images else 3):
                    pids = found
                    cpu0 = {n: _cpu_seconds(p) for n, p in pids.items()}
                    t0 = time.monotonic()
            if pids and probe.inputs:
                # the last reading of each node while it still runs (an exited node reads NaN)
                now = {n: _cpu_seconds(p) for n, p in pids.items()}
                if all(np.isfinite(v) for v in now.values()):
                    cpu1, t1 = now, time.monotonic()
            time.sleep(0.1)
        err = proc.stderr.read()
        if proc.returncode != 0:
            raise RuntimeError(f'physguide run failed ({proc.returncode}): {err.strip().splitlines()[-3:]}')
    ins, outs, sts = probe.inputs, probe.outputs, probe.statuses
    lat = np.array([(outs[s] - ins[s]) * 1000.0 for s in ins if s in outs])
    first_in = min(ins.values()) if ins else 0.0
    last_in = max(ins.values()) if ins else 0.0
    during = sum(1 for s in ins if s in sts and sts[s] <= last_in)
    cpu = {}
    if pids and t0 is not None and cpu1:
        wall = max(t1 - t0, 1e-9)
        cpu = {n: round(100.0 * (cpu1[n] - cpu0[n]) / wall, 1) for n in pids
               if np.isfinite(cpu1[n] - cpu0[n])}          # a node that has already exited is left out
    span = (max(ins) - min(ins)) / 1e9 if len(ins) > 1 else 0.0        # of the input stamps
    stamp_hz = (len(ins) - 1) / span if span > 0 else 30.0
    return {'rate': rate, 'offered_hz': round(stamp_hz * rate, 1), **probe.accounting(),
            'sustained_fps': round(during / max(last_in - first_in, 1e-9), 1),
            'latency_ms': {'p50': round(float(np.percentile(lat, 50)), 1) if lat.size else None,
                           'p95': round(float(np.percentile(lat, 95)), 1) if lat.size else None,
                           'max': round(float(lat.max()), 1) if lat.size else None},
            'late': int((lat > late_ms).sum()), 'cpu_percent': cpu}


def run_bench(bag: str | Path | None = None, body: str | Path | None = None, fast_rate: float = 4.0,
              late_ms: float = 200.0, json_path: str | None = None, extra: dict | None = None,
              video: str | Path | None = None, images: bool = True) -> int:
    """Keypoint input (30 Hz and fast), then image input through the detector (30 Hz)."""
    bag = Path(bag) if bag else SAMPLE
    body = Path(body) if body else (SAMPLE_BODY if bag == SAMPLE else None)
    sets = split_overrides(extra or {})
    results = {'bag': str(bag), 'estimator': sets['motion_estimator'], 'tracker': sets['physics_tracker'],
               'cases': {}}
    with tempfile.TemporaryDirectory(prefix='physguide-bench-video-') as tmp:
        bag60 = Path(tmp) / 'keypoints_60hz'
        write_faster_bag(bag, bag60, 2)
        cases = [('keypoints_30hz', bag, body, 1.0, False), ('keypoints_60hz', bag60, body, 1.0, False),
                 ('keypoints_fast', bag, body, fast_rate, False)]
        if images:
            from .videobag import write_video_bag
            src = Path(video) if video else person_video(Path(tmp) / 'person.avi')
            image_bag = Path(tmp) / 'images'
            write_video_bag(src, image_bag, progress=False, start_s=100.0)
            results['video'] = str(video) if video else 'scikit-image astronaut, panned (generated)'
            cases.append(('images_30hz', image_bag, None, 1.0, True))
            if not video:
                hd = person_video(Path(tmp) / 'person_1080p.avi', size=(1920, 1080))
                hd_bag = Path(tmp) / 'images_1080p'
                write_video_bag(hd, hd_bag, progress=False, start_s=100.0)
                cases.append(('images_1080p_30hz', hd_bag, None, 1.0, True))
        for name, b, bd, rate, img in cases:
            probe = _Probe(images=img)
            try:
                r = run_case(probe, b, bd, rate, late_ms, extra or {}, img)
            finally:
                probe.close()
            results['cases'][name] = r
            lat = r['latency_ms']
            print(f'{name:>15}: offered {r["offered_hz"]:.0f} Hz, {r["frames_out"]}/{r["frames_in"]} frames out, '
                  f'sustained {r["sustained_fps"]:.1f} fps, latency p50 {lat["p50"]} ms p95 {lat["p95"]} ms '
                  f'max {lat["max"]} ms, {r["late"]} late (> {late_ms:.0f} ms), {r["no_pose"]} without a pose, '
                  f'dropped {r["dropped"]} (with a status), {r["no_status"]} without any status; CPU % '
                  + ', '.join(f'{n} {v}' for n, v in sorted(r['cpu_percent'].items())), flush=True)
    if json_path:
        Path(json_path).parent.mkdir(parents=True, exist_ok=True)
        Path(json_path).write_text(json.dumps(results, indent=1))
        print(f'wrote: {json_path}')
    return 0


# --- soak --------------------------------------------------------------------------------------
def write_soak_bag(source: Path, out: Path, minutes: float, rate: float, gap_s: float = 1.0) -> int:
    """``source`` (a synthetic keypoint bag) repeated with continuing stamps until it lasts
    ``minutes`` of wall time at playback ``rate``, with ``gap_s`` of empty frames between
    repetitions (the person leaves and comes back: the estimator ends the track and restarts)."""
    from .bagio import BagWriter, read_messages, typestore
    store = typestore()
    msgs = [(m.topic, m.msgtype, m.log_time_ns, store.deserialize_cdr(m.data, m.msgtype))
            for m in read_messages(source, ['/keypoints', '/camera_info', '/ground_truth/camera_pose'])]
    t0 = msgs[0][2]
    span = msgs[-1][2] - t0
    period = 1_000_000_000 // 30
    total = int(minutes * 60e9 * rate)
    frames = 0
    with BagWriter(out, 'mcap') as bag:
        for topic, msgtype in {(m[0], m[1]) for m in msgs}:
            bag.add_topic(topic, msgtype)
        offset = 0
        kp_template = next(m for m in msgs if m[0] == '/keypoints')[3]
        while offset < total:
            for topic, msgtype, t, msg in msgs:
                ts = t + offset
                msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(ts, 1_000_000_000)
                bag.write(topic, ts, store.serialize_cdr(msg, msgtype))
                frames += topic == '/keypoints'
            # the gap: empty detections
            for k in range(1, int(gap_s * 30) + 1):
                ts = t0 + offset + span + k * period
                empty = kp_template
                empty.header.stamp.sec, empty.header.stamp.nanosec = divmod(ts, 1_000_000_000)
                x, y, c, pid = empty.x, empty.y, empty.confidence, empty.person_id
                empty.x = empty.y = empty.confidence = np.zeros(0, np.float32)
                empty.person_id = -1
                bag.write('/keypoints', ts, store.serialize_cdr(empty, 'physguide_msgs/msg/Keypoints2D'))
                empty.x, empty.y, empty.confidence, empty.person_id = x, y, c, pid
                frames += 1
            offset += span + int((gap_s * 30 + 1) * period)
    return frames


def _rss_mb(pid: int) -> float:
    try:
        for line in Path(f'/proc/{pid}/status').read_text().splitlines():
            if line.startswith('VmRSS:'):
                return int(line.split()[1]) / 1024.0
    except OSError:
        pass
    return float('nan')


def run_soak(bag: Path, body: Path, minutes: float, rate: float, json_path: str | None = None,
             extra: dict | None = None) -> int:
    """Replay a long bag at ``rate``; memory per node and latency per minute."""
    with tempfile.TemporaryDirectory(prefix='physguide-soak-') as tmp:
        soak = Path(tmp) / 'soak'
        frames = write_soak_bag(bag, soak, minutes, rate)
        print(f'soak input: {frames} keypoint frames, {frames / (30.0 * rate) / 60:.1f} min at {30 * rate:.0f} Hz',
              flush=True)
        probe = _Probe()
        samples = []
        cfg = Path(tmp) / 'graph.yaml'
        cfg.write_text(yaml.safe_dump(_graph(soak, body, rate, extra or {}, False)))
        proc = subprocess.Popen([sys.executable, '-m', 'physguide_bringup.cli', 'run', '-c', str(cfg), '--processes'],
                                stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
        try:
            pids, t_next = {}, time.monotonic()
            while proc.poll() is None:
                if not pids:
                    found = _node_pids(proc.pid)
                    pids = found if len(found) == 3 else {}
                if pids and time.monotonic() >= t_next:
                    samples.append((time.monotonic(), {n: _rss_mb(p) for n, p in pids.items()}))
                    t_next += 10.0
                time.sleep(0.2)
            err = proc.stderr.read()
        finally:
            if proc.poll() is None:
                proc.terminate()
                proc.wait(timeout=30)
            probe.close()
        if proc.returncode != 0:
            raise RuntimeError(f'physguide run failed ({proc.returncode}): {err.strip().splitlines()[-3:]}')
    ins, outs = probe.inputs, probe.outputs
    start = min(ins.values()) if ins else 0.0
    per_min = {}
    for s, t in ins.items():
        if s in outs:
            per_min.setdefault(int((t - start) // 60), []).append((outs[s] - t) * 1000.0)
    last_in = max(ins.values()) if ins else 0.0
    minutes_rows = [{'minute': m, 'frames': len(v), 'p50_ms': round(float(np.percentile(v, 50)), 1),
                     'p95_ms': round(float(np.percentile(v, 95)), 1),
                     'complete': start + 60.0 * (m + 1) <= last_in} for m, v in sorted(per_min.items())]
    # drift between the first and the last complete minute (a partial last minute holds the end of
    # the input, whose last frames wait for the flush)
    complete = [r for r in minutes_rows if r['complete']] or minutes_rows
    rss = {}
    if len(samples) >= 2:
        first = next((s for s in samples if s[0] - samples[0][0] >= 60.0), samples[0])
        rss = {n: {'after_1_min_mb': round(first[1][n], 1), 'end_mb': round(samples[-1][1][n], 1),
                   'growth_mb': round(samples[-1][1][n] - first[1][n], 1)} for n in samples[-1][1]
               if np.isfinite(samples[-1][1][n] - first[1][n])}   # nodes still running at the end
    result = {**probe.accounting(), 'rate': rate, 'latency_per_minute': minutes_rows, 'rss': rss,
              'latency_drift_ms': round(complete[-1]['p50_ms'] - complete[0]['p50_ms'], 1)
              if complete else None}
    for r in minutes_rows:
        print(f'  minute {r["minute"]:>2}: {r["frames"]} frames, latency p50 {r["p50_ms"]} ms, p95 {r["p95_ms"]} ms'
              + ('' if r['complete'] else ' (partial: the end of the input)'))
    print(f'soak: {result["frames_out"]}/{result["frames_in"]} frames out ({result["no_pose"]} reported without '
          f'a pose, {result["dropped"]} dropped), latency drift (p50, last complete minute - first) '
          f'{result["latency_drift_ms"]} ms; memory growth after the first minute: '
          + ', '.join(f'{n} {v["growth_mb"]:+.1f} MB (end {v["end_mb"]:.0f} MB)' for n, v in sorted(rss.items())))
    if json_path:
        Path(json_path).parent.mkdir(parents=True, exist_ok=True)
        Path(json_path).write_text(json.dumps(result, indent=1))
        print(f'wrote: {json_path}')
    return 0
