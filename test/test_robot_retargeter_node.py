"""robot_retargeter over real DDS: a recorded run played through the node, one robot JointState per input."""

import csv

import numpy as np
import pytest

from helpers import CONFIG, physguide

from physguide_bringup.bagio import read_messages
from physguide_bringup.export import write_run_bag
from physguide_physics.datadir import default_data_dir
from physguide_physics.humanoid import BodyDims, build_humanoid
from physguide_physics.mocap.bvh import WORLD_TO_BVH, read_bvh

DATA = default_data_dir()
HAVE_ROBOTS = DATA is not None and (DATA / 'robots' / 'g1' / 'g1_29dof.xml').is_file()
needs_robots = pytest.mark.skipif(not HAVE_ROBOTS, reason='no robot models found (set PHYSGUIDE_DATA to the '
                                                          'folder holding robots/g1)')
N = 45
NAN_FRAME = 30


def _stepping(hum, n=N, fps=30.0):
    """A standard body stepping in place with arm swing (seeded, smooth), and its foot contacts."""
    t = np.arange(n) / fps
    q = np.tile(hum.rest_qpos(), (n, 1))
    idx = {h: 7 + i for i, h in enumerate(hum.hinges)}
    phase = 2 * np.pi * 0.8 * t
    lift_l, lift_r = np.clip(np.sin(phase), 0, None), np.clip(-np.sin(phase), 0, None)
    for side, lift in (('left', lift_l), ('right', lift_r)):
        q[:, idx[f'{side}_hip_y']] = 0.5 * lift
        q[:, idx[f'{side}_knee_y']] = 1.0 * lift
        q[:, idx[f'{side}_ankle_y']] = -0.5 * lift
        q[:, idx[f'{side}_shoulder_y']] = 0.4 * np.sin(phase) * (1 if side == 'right' else -1)
    q[:, 0] = 0.1 * t
    contacts = np.stack([lift_l < 0.05, lift_r < 0.05], axis=1)
    return q, contacts


@needs_robots
def test_recorded_run_through_the_node_gives_one_command_per_input(tmp_path):
    hum = build_humanoid(BodyDims.standard(1.75))
    q, contacts = _stepping(hum)
    q[NAN_FRAME, 20] = np.nan                      # a broken frame: held, with a status
    bag = tmp_path / 'run'
    write_run_bag(q, hum, bag, contacts=contacts)
    out = tmp_path / 'robot_out'
    res = physguide('run', '-c', str(CONFIG / 'robot_replay.yaml'), '--processes',
                    '-p', f'bag_player.bag={bag}', '-p', f'bag_recorder.output={out}', timeout=180)
    assert res.returncode == 0, res.stderr[-3000:]

    from rclpy.serialization import deserialize_message
    from physguide_msgs.msg import TrackingStatus
    from sensor_msgs.msg import JointState
    from trajectory_msgs.msg import JointTrajectory
    inputs = [deserialize_message(m.data, JointState) for m in read_messages(bag, ['/joint_states'])]
    cmds = [deserialize_message(m.data, JointState) for m in read_messages(out, ['/robot/joint_states'])]
    status = [deserialize_message(m.data, TrackingStatus) for m in read_messages(out, ['/robot/status'])]
    traj = [deserialize_message(m.data, JointTrajectory) for m in read_messages(out, ['/robot/joint_trajectory'])]
    stamp = lambda m: (m.header.stamp.sec, m.header.stamp.nanosec)      # noqa: E731
    lost = sorted({stamp(m) for m in inputs} - {stamp(m) for m in cmds})
    assert len(cmds) == len(inputs) == N, f'{len(inputs)} inputs, {len(cmds)} commands; no command for {lost}'
    assert [stamp(m) for m in cmds] == [stamp(m) for m in inputs]      # one per input, at the input stamp
    assert len(cmds[0].name) == 29 and cmds[0].name[0] == 'left_hip_pitch_joint'
    pos = np.array([m.position for m in cmds])
    assert np.all(np.isfinite(pos))
    from physguide_physics.robot.retarget import RobotRetargeter
    rt = RobotRetargeter('g1', hum)
    assert np.all(pos >= rt.lower - 1e-9) and np.all(pos <= rt.upper + 1e-9)
    stamps = {stamp(m) for m in inputs}
    reasons = {stamp(m): m.reason for m in status if stamp(m) in stamps}
    bad = stamp(inputs[NAN_FRAME])
    assert len(reasons) == N and reasons[bad] == 'invalid_input'
    others = {r for s, r in reasons.items() if s != bad}
    assert others == {'ok'}, others
    # the bag ends and the graph drains for longer than input_timeout: the input is reported lost
    assert status[-1].reason == 'input_lost' and not status[-1].success
    assert np.allclose(pos[NAN_FRAME], pos[NAN_FRAME - 1])               # held
    assert not np.allclose(pos[5], pos[20])                               # it moves with the input
    assert len(traj) == N and len(traj[0].points) == 4 and list(traj[0].joint_names) == list(cmds[0].name)

    # export: the recorded robot commands as CSV, the human run as BVH
    csv_path, bvh_path = tmp_path / 'robot.csv', tmp_path / 'human.bvh'
    good = tmp_path / 'run_ok'
    q_ok = q.copy()
    q_ok[NAN_FRAME] = q_ok[NAN_FRAME - 1]
    write_run_bag(q_ok, hum, good, contacts=contacts)
    res = physguide('export', '--bag', str(good), '--bvh', str(bvh_path), '--robot-csv', str(csv_path))
    assert res.returncode == 0, res.stderr
    rows = list(csv.reader(csv_path.open()))
    assert len(rows) == N + 1 and rows[0][:3] == ['time', 'stamp_ns', 'root_x'] and len(rows[0]) == 2 + 7 + 29
    assert 'retargeted onto g1' in res.stdout
    clip = read_bvh(bvh_path)
    assert clip.frames == N and round(clip.fps) == 30
    import mujoco
    m = hum.model()
    d = mujoco.MjData(m)
    d.qpos[:] = q_ok[17]
    mujoco.mj_kinematics(m, d)
    want = d.xpos[m.body('left_ankle').id] @ WORLD_TO_BVH.T * 100     # cm, Y up
    assert np.allclose(clip.positions[17, clip.index('left_ankle')], want, atol=1e-3)


def test_export_bvh_reads_back_without_robot_data(tmp_path):
    hum = build_humanoid(BodyDims.standard(1.6))
    rng = np.random.default_rng(4)
    q, contacts = _stepping(hum, n=12)
    quat = rng.normal(size=4)
    q[:, 3:7] = quat / np.linalg.norm(quat)
    write_run_bag(q, hum, tmp_path / 'run', contacts=contacts)
    res = physguide('export', '--bag', str(tmp_path / 'run'), '--bvh', str(tmp_path / 'h.bvh'), '--height', '1.6')
    assert res.returncode == 0, res.stderr
    clip = read_bvh(tmp_path / 'h.bvh')
    import mujoco
    m = hum.model()
    d = mujoco.MjData(m)
    from physguide_physics.humanoid import tree_order
    names = tree_order()
    for f in (0, 11):
        d.qpos[:] = q[f]
        mujoco.mj_kinematics(m, d)
        want = d.xpos[[m.body(b).id for b in names]] @ WORLD_TO_BVH.T * 100
        assert np.abs(clip.positions[f, [clip.index(b) for b in names]] - want).max() < 1e-3
    bad = physguide('export', '--bag', str(tmp_path / 'nope'), '--bvh', str(tmp_path / 'x.bvh'))
    assert bad.returncode == 1 and 'physguide export: error' in bad.stderr
    none = physguide('export', '--bag', str(tmp_path / 'run'))
    assert none.returncode == 2


def test_export_takes_the_runs_body_refuses_another_and_creates_folders(tmp_path):
    tall = build_humanoid(BodyDims.standard(1.99))
    q, contacts = _stepping(tall, n=10)
    write_run_bag(q, tall, tmp_path / 'run', contacts=contacts)      # carries /body, as the tracker's runs do
    out = tmp_path / 'new' / 'folder' / 'h.bvh'
    res = physguide('export', '--bag', str(tmp_path / 'run'), '--bvh', str(out))
    assert res.returncode == 0, res.stderr
    clip = read_bvh(out)                                  # the run's 1.99 m body, not a default 1.75 m one
    shin = clip.rest_positions[clip.index('left_ankle')] - clip.rest_positions[clip.index('left_knee')]
    assert np.allclose(shin, WORLD_TO_BVH @ tall.dims.offset('left_ankle') * 100, atol=1e-3)
    bad = physguide('export', '--bag', str(tmp_path / 'run'), '--bvh', str(tmp_path / 'x.bvh'), '--height', '1.75')
    assert bad.returncode == 1 and '1.99 m' in bad.stderr and '1.75 m' in bad.stderr
    assert 'Traceback' not in bad.stderr and not (tmp_path / 'x.bvh').exists()
    same = physguide('export', '--bag', str(tmp_path / 'run'), '--bvh', str(tmp_path / 'y.bvh'), '--height', '1.99')
    assert same.returncode == 0, same.stderr
