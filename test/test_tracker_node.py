"""physics_tracker over real DDS: track_motion answered from another process, outputs published."""

import json
import subprocess
import sys

from helpers import start_physguide, stop, wait_for_nodes

CLIENT = r'''
import json, sys, time
import numpy as np
import rclpy
from builtin_interfaces.msg import Time
from physguide_msgs.srv import TrackMotion
from sensor_msgs.msg import JointState
from physguide_msgs.msg import ContactArray, TrackingStatus
from physguide_physics.humanoid import BodyDims, build_humanoid

hum = build_humanoid(BodyDims.standard(1.75))
rclpy.init()
node = rclpy.create_node('tracker_client')
got = {'joint_states': [], 'contacts': [], 'tracking_status': []}
node.create_subscription(JointState, 'joint_states', got['joint_states'].append, 100)
node.create_subscription(ContactArray, 'contacts', got['contacts'].append, 100)
node.create_subscription(TrackingStatus, 'tracking_status', got['tracking_status'].append, 100)
cli = node.create_client(TrackMotion, 'track_motion')
assert cli.wait_for_service(timeout_sec=30), 'no track_motion service'
time.sleep(0.5)

def call(req):
    fut = cli.call_async(req)
    rclpy.spin_until_future_complete(node, fut, timeout_sec=60)
    return fut.result()

n = 12
req = TrackMotion.Request()
req.frame_stamps = [Time(sec=50, nanosec=i * 33_333_333) for i in range(n)]
req.qpos_names = hum.qpos_names()
req.reference_qpos = np.tile(hum.rest_qpos(), (n, 1)).ravel().tolist()
req.commit_frames = 5
ok = call(req)
bad = TrackMotion.Request()
bad.frame_stamps = req.frame_stamps[:3]
bad.qpos_names = req.qpos_names
bad.reference_qpos = req.reference_qpos[:10]
rejected = call(bad)
part = TrackMotion.Request()                  # the next 6 frames: 2 committed, only those simulated
part.frame_stamps = [Time(sec=51, nanosec=i * 33_333_333) for i in range(6)]
part.qpos_names = req.qpos_names
part.reference_qpos = np.tile(hum.rest_qpos(), (6, 1)).ravel().tolist()
part.commit_frames, part.simulate_frames = 2, 2
part_ok = call(part)
part.simulate_frames = 1                      # fewer than it commits
part_bad = call(part)
part.commit_frames, part.simulate_frames, part.motion_only = 0, 0, True   # a guided step's call
motion = call(part)
run = TrackMotion.Request()                   # a reference that runs away sideways at 8 m/s ...
run.frame_stamps = [Time(sec=52, nanosec=i * 33_333_333) for i in range(6)]
run.qpos_names = req.qpos_names
away = np.tile(hum.rest_qpos(), (6, 1))
away[:, 1] += np.arange(6) * 8.0 / 30.0
run.reference_qpos = away.ravel().tolist()
run.commit_frames = 3
run.tentative = True                          # tentative, no fallback: commits nothing, publishes nothing
declined = call(run)
run.tentative = False
run.fallback_qpos = np.tile(hum.rest_qpos(), (6, 1)).ravel().tolist()   # ... and standing as its fallback
fell = call(run)
run.fallback_qpos = run.fallback_qpos[:7]
fell_bad = call(run)
deadline = time.monotonic() + 10
while time.monotonic() < deadline and min(len(v) for v in got.values()) < 10:   # all three topics
    rclpy.spin_once(node, timeout_sec=0.1)
print(json.dumps({
    'accepted': ok.accepted, 'success': list(ok.success), 'nq': len(ok.tracked_qpos) // n,
    'joints': len(ok.tracked_joint_positions), 'names': list(ok.joint_names), 'contacts': len(ok.contacts),
    'feet': [c.body_name for c in ok.contacts[-1].contacts if c.in_contact],
    'rejected': rejected.accepted, 'why': rejected.message,
    'part': [part_ok.accepted, len(part_ok.tracked_qpos) // (7 + len(hum.hinges)), len(part_ok.success),
             len(part_ok.contacts)],
    'part_bad': [part_bad.accepted, part_bad.message],
    'motion_only': [motion.accepted, len(motion.tracked_qpos) // (7 + len(hum.hinges)), len(motion.success),
                    len(motion.tracked_joint_positions), len(motion.contacts)],
    'js_stamps': [m.header.stamp.nanosec for m in got['joint_states']],
    'js_names': list(got['joint_states'][0].name) if got['joint_states'] else [],
    'status': [m.reason for m in got['tracking_status']], 'contact_msgs': len(got['contacts']),
    'finite': bool(np.all(np.isfinite(ok.tracked_qpos))),
    'fallback': [fell.accepted, fell.fallback, list(fell.success), ok.fallback],
    'tentative': [declined.accepted, declined.committed, declined.fallback, all(declined.success[:3]),
                  ok.committed, fell.committed],
    'fallback_bad': [fell_bad.accepted, fell_bad.message],
}))
'''


def test_track_motion_from_another_process(tmp_path):
    cfg = tmp_path / 'g.yaml'
    cfg.write_text('graph:\n  nodes:\n    - {name: physics_tracker, executable: physics_tracker}\n'
                   'physics_tracker:\n  ros__parameters:\n    publish_tf: false\n')
    graph = start_physguide('run', '-c', str(cfg))
    try:
        wait_for_nodes('physics_tracker')
        res = subprocess.run([sys.executable, '-c', CLIENT], capture_output=True, text=True, timeout=120)
    finally:
        code, _, err = stop(graph)
    assert res.returncode == 0, res.stderr[-3000:]
    out = json.loads(res.stdout.strip().splitlines()[-1])
    assert out['accepted'] and all(out['success']) and out['finite']
    assert out['nq'] == 7 + len(out['js_names']) and out['joints'] == 12 * 24 * 3 and len(out['names']) == 24
    assert out['contacts'] == 12 and {'left_ankle', 'right_ankle'} <= set(out['feet'])
    assert not out['rejected'] and 'reference_qpos has 10 values' in out['why']
    assert out['part'] == [True, 2, 2, 2]          # simulate_frames: the response holds those frames
    assert not out['part_bad'][0] and 'simulate_frames 1 is outside' in out['part_bad'][1]
    assert out['motion_only'] == [True, 6, 6, 0, 0]      # the motion alone: no joints, no contacts
    # the runaway reference fails; the tracker commits its standing fallback, which tracks every frame
    assert out['fallback'] == [True, True, [True] * 6, False]
    assert not out['fallback_bad'][0] and 'fallback_qpos has 7 values' in out['fallback_bad'][1]
    # sent tentatively first, without the fallback, it failed and was neither committed nor published
    assert out['tentative'] == [True, False, False, False, True, True]
    # the committed frames, in order (5, then 2 of the partly simulated request, then 3 of the fallback;
    # none of the declined tentative commit)
    assert out['js_stamps'] == [i * 33_333_333 for i in range(5)] + [0, 33_333_333] + [0, 33_333_333, 66_666_666]
    assert out['js_names'][0] == 'left_hip_x'
    assert out['status'] == ['ok'] * 10 and out['contact_msgs'] == 10
    assert code == 0, err
