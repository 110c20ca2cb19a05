"""The encoder mean's fallback over real DDS: the estimator's service backend (as in the
motion_estimator node) against a physics_tracker process whose ``fail_error`` is strict enough for
the sample walk to fall back. Each commit is tentative; a declined one goes again with the mean's
window. The final frames are those of the in-process tracker bit for bit, and the tracker
publishes each frame once, in order (none of a declined commit)."""

import json
import subprocess
import sys

from helpers import ROOT, start_physguide, stop, wait_for_nodes

from physguide_bringup.demo import SAMPLE_BODY

STRICT = 0.12           # the tracker's fail_error (default 0.3): failures on the sample walk

CLIENT = r'''
import json, sys, threading, time
sys.path.insert(0, sys.argv[1])
import numpy as np
import rclpy
from rclpy.executors import SingleThreadedExecutor
from sensor_msgs.msg import JointState
from builtin_interfaces.msg import Time
from walk_sample import load_sample_walk
from physguide_perception.runtime import MotionModels
from physguide_perception.sampling import EstimatorConfig, LocalTracker, SlidingWindowEstimator
from physguide_perception.nodes.motion_estimator import ServiceTracker
from physguide_physics.tracker import Tracker, TrackerConfig

kps, _, cam, hum = load_sample_walk()
models = MotionModels()
rclpy.init()
node = rclpy.create_node('fallback_client')
published = []
node.create_subscription(JointState, 'joint_states',
                         lambda m: published.append(m.header.stamp.sec * 10**9 + m.header.stamp.nanosec), 1000)
ex = SingleThreadedExecutor()
ex.add_node(node)
threading.Thread(target=ex.spin, daemon=True).start()


class Counting(ServiceTracker):
    def __init__(self, *a, **kw):
        super().__init__(*a, **kw)
        self.tentative = self.declined = self.with_fallback = 0

    def _outcome(self, resp, n):
        out = super()._outcome(resp, n)
        self.declined += not out.committed
        return out

    def _request(self, qpos, commit, stamps, frames, fallback=None, tentative=False):
        self.tentative += bool(tentative)
        self.with_fallback += fallback is not None
        return super()._request(qpos, commit, stamps, frames, fallback, tentative)


service = Counting(node, hum.qpos_names(), 30.0, 'world')
assert service.client.wait_for_service(timeout_sec=30), 'no track_motion service'
time.sleep(0.5)                    # the joint_states subscription matched


def run(backend):
    est = SlidingWindowEstimator(models, hum, cam, EstimatorConfig(), backend, seed=0)
    out = []
    for f in range(len(kps)):
        out += est.push(Time(sec=100 + f // 30, nanosec=(f % 30) * 33_333_333), kps[f])
        out += est.poll()
    return out + est.flush(), est.fallbacks


dds, dds_fallbacks = run(service)
local, local_fallbacks = run(LocalTracker(Tracker(hum, TrackerConfig(fail_error=float(sys.argv[2])))))
deadline = time.monotonic() + 10
while time.monotonic() < deadline and len(published) < sum(fr.qpos is not None for fr in dds):
    time.sleep(0.1)
same = all((a.qpos is None and b.qpos is None) or (np.array_equal(a.qpos, b.qpos) and
                                                   np.array_equal(a.kinematic, b.kinematic))
           for a, b in zip(dds, local))
ns = lambda t: t.sec * 10**9 + t.nanosec    # noqa: E731
print(json.dumps({
    'frames': len(kps), 'dds_stamps': [ns(fr.stamp) for fr in dds], 'local_stamps': [ns(fr.stamp) for fr in local],
    'status_same': [a.status for a in dds] == [b.status for b in local], 'same': same,
    'fallbacks': [dds_fallbacks, local_fallbacks],
    'calls': [service.tentative, service.declined, service.with_fallback],
    'published': published, 'posed': [ns(fr.stamp) for fr in dds if fr.qpos is not None],
}))
'''


def test_declined_commits_fall_back_over_dds_as_in_process(tmp_path):
    cfg = tmp_path / 'g.yaml'
    cfg.write_text('graph:\n  nodes:\n    - {name: physics_tracker, executable: physics_tracker}\n'
                   'physics_tracker:\n  ros__parameters:\n    publish_tf: false\n'
                   f'    fail_error: {STRICT}\n    body: {json.dumps(str(SAMPLE_BODY))}\n')
    graph = start_physguide('run', '-c', str(cfg))
    try:
        wait_for_nodes('physics_tracker')
        res = subprocess.run([sys.executable, '-c', CLIENT, str(ROOT / 'physguide_perception' / 'test'), str(STRICT)],
                             capture_output=True, text=True, timeout=300)
    finally:
        code, _, err = stop(graph)
    assert res.returncode == 0, res.stderr[-3000:]
    out = json.loads(res.stdout.strip().splitlines()[-1])
    assert out['dds_stamps'] == out['local_stamps'] and len(out['dds_stamps']) == out['frames']
    assert out['same'] and out['status_same']
    tentative, declined, with_fallback = out['calls']
    assert out['fallbacks'][0] == out['fallbacks'][1] > 0       # frames committed from the mean's window
    assert 0 < declined == with_fallback < tentative            # the mean's window went only where declined
    assert out['published'] == out['posed']                     # each tracked frame published once, in order
    assert code == 0, err
