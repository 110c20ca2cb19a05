"""Robot retargeting core: mappings, user models, the mink solver on real motion, the safety stage."""

import numpy as np
import pytest

from physguide_physics.datadir import default_data_dir
from physguide_physics.humanoid import BodyDims, build_humanoid
from physguide_physics.robot.bench import stance_sliding
from physguide_physics.robot.mapping import (MappingError, MissingBodiesError, load_mapping, load_robot_spec)
from physguide_physics.robot.retarget import RetargetConfig, RobotRetargeter
from physguide_physics.robot.safety import SafetyConfig, SafetyFilter
from physguide_physics.robot.stream import FrameAssembler

DATA = default_data_dir()
HAVE_ROBOTS = DATA is not None and (DATA / 'robots' / 'g1' / 'g1_29dof.xml').is_file()
needs_robots = pytest.mark.skipif(not HAVE_ROBOTS, reason='no robot models found (set PHYSGUIDE_DATA to the '
                                                          'folder holding robots/g1 and robots/h1)')
WALK = 'TMoCo_InverseKinematics__bvh__02_01'

USER_MJCF = '''
<mujoco model="two_links">
  <worldbody>
    <body name="pelvis" pos="0 0 1">
      <freejoint/>
      <geom type="sphere" size="0.1"/>
      <body name="torso_link" pos="0 0 0.2">
        <joint name="waist" axis="0 0 1" range="-1 1"/>
        <geom type="sphere" size="0.1"/>
      </body>
    </body>
  </worldbody>
</mujoco>
'''


def test_mapping_names_missing_bodies_of_a_user_model():
    mapping = load_mapping('g1')
    with pytest.raises(MissingBodiesError) as err:
        load_robot_spec(mapping, xml=USER_MJCF)
    missing = set(err.value.missing)
    assert {'left_ankle_roll_link', 'right_wrist_yaw_link', 'left_shoulder_pitch_link'} <= missing
    assert 'pelvis' not in missing and 'torso_link' not in missing
    assert 'left_ankle_roll_link' in str(err.value) and 'its bodies are: pelvis, torso_link' in str(err.value)
    # the same through the retargeter's constructor (what a node parameter reaches)
    with pytest.raises(MissingBodiesError):
        RobotRetargeter('g1', build_humanoid(BodyDims.standard(1.7)), xml=USER_MJCF)


def test_bad_mapping_files_are_named(tmp_path):
    bad = tmp_path / 'bad.yaml'
    bad.write_text('model: x.xml\narms: {}\nframes: {pelvis: {body: pelvis}, elbow: {body: e}}\n')
    with pytest.raises(MappingError, match='unknown roles elbow'):
        load_mapping(str(bad))
    with pytest.raises(MappingError, match='unknown robot'):
        load_mapping('no_such_robot')


def test_safety_filter_lowpass_clamps_and_hold():
    f = SafetyFilter(np.array([-1.0, -1.0]), np.array([1.0, 1.0]), np.array([2.0, 100.0]),
                     SafetyConfig(cutoff_hz=5.0))
    dt = 1 / 30
    assert np.allclose(f(np.zeros(2), dt), 0.0)
    a = 1 - np.exp(-2 * np.pi * 5.0 * dt)
    out = f(np.array([0.5, 0.5]), dt)
    assert out[1] == pytest.approx(a * 0.5)                 # low-pass, first-order
    assert out[0] == pytest.approx(2.0 * dt)                # velocity clamp (2 rad/s)
    for _ in range(200):
        out = f(np.array([5.0, -5.0]), dt)
    assert np.allclose(out, [1.0, -1.0])                    # limit clamp
    held = f(np.array([np.nan, 0.0]), dt)
    assert np.allclose(held, out) and np.all(np.isfinite(held))
    assert SafetyFilter(np.zeros(1), np.ones(1), np.ones(1)).hold() is None


def test_frame_assembler_matches_parts_by_stamp():
    asm = FrameAssembler(wait_for=('root', 'contacts'), timeout=0.2)
    asm.add('joints', 2, (['a'], np.zeros(1)), now=0.0)
    asm.add('joints', 1, (['a'], np.zeros(1)), now=0.0)
    asm.add('root', 1, np.zeros(7), now=0.0)
    assert asm.ready(0.01) == []                            # frame 1 still lacks contacts
    asm.add('contacts', 2, np.zeros(2, bool), now=0.02)
    asm.add('root', 2, np.zeros(7), now=0.02)
    frames = asm.ready(0.03)                                # 2 complete: 1 goes first, without contacts
    assert [f.stamp_ns for f in frames] == [1, 2] and frames[0].contacts is None
    assert not asm.add('root', 1, np.zeros(7), now=0.04)    # late part of a released frame
    asm.add('joints', 3, (['a'], np.zeros(1)), now=1.0)
    assert asm.ready(1.1) == [] and [f.stamp_ns for f in asm.ready(1.3)] == [3]   # timeout


def _check_motion(rt, res, contacts):
    assert np.all(np.isfinite(res.qpos))
    assert not np.any((res.joints < rt.lower - 1e-9) | (res.joints > rt.upper + 1e-9)), 'joint limit violated'
    speed = np.abs(np.diff(res.joints, axis=0)) * rt.config.fps
    assert np.all(speed <= rt.velocity_limit * (1 + 1e-6) + 1e-9), 'velocity limit violated'
    slide = stance_sliding(res.soles, contacts)
    assert slide['drift_max'] <= 0.01, f'stance foot slid {slide["drift_max"] * 1000:.1f} mm'
    return slide


@needs_robots
def test_standing_pose_on_g1():
    hum = build_humanoid(BodyDims.standard(1.75))
    rt = RobotRetargeter('g1', hum)
    assert len(rt.joint_names) == 29 and rt.joint_names[0] == 'left_hip_pitch_joint'
    n = 30
    q = np.tile(hum.rest_qpos(), (n, 1))
    contacts = np.ones((n, 2), bool)
    res = rt.retarget_clip(q, contacts)
    _check_motion(rt, res, contacts)
    assert np.all(res.stance[1:])                           # both feet pinned after the first frame
    assert np.abs(res.soles[1:, :, 2]).max() < 0.003        # soles on the floor
    # standing maps to the robot's standing rest pose: pelvis at its standing height, joints near rest
    assert res.qpos[-1, 2] == pytest.approx(rt.rest_qpos[2], abs=0.02)
    assert np.abs(res.joints[-1] - rt.rest_qpos[rt.qadr]).max() < 0.15
    assert res.effector_error[-1].max() < 0.03


@needs_robots
def test_walking_clip_on_g1_keeps_limits_and_planted_feet(tmp_path_factory):
    from physguide_physics.dataset import build, load_clip
    from physguide_physics.datadir import default_mocap_dir
    from physguide_physics.body import body_from_json
    mocap = default_mocap_dir()
    if mocap is None:
        pytest.skip('no motion capture data found (set PHYSGUIDE_DATA)')
    out = tmp_path_factory.mktemp('walk')
    report = build(mocap, out, progress=False, only=[WALK])
    assert [c['clip'] for c in report['clips']] == [WALK]
    clip = load_clip(out / 'clips' / f'{WALK}.npz')
    hum = build_humanoid(body_from_json(out / 'bodies' / f'{clip["body"]}.json'))
    rt = RobotRetargeter('g1', hum, config=RetargetConfig())
    contacts = np.asarray(clip['contacts'], bool)
    assert contacts.any(axis=0).all() and (~contacts).any(axis=0).all()    # a walk: stance and swing per foot
    res = rt.retarget_clip(clip['qpos'].astype(np.float64), contacts)
    slide = _check_motion(rt, res, contacts)
    assert slide['max'] < 0.01
    assert np.all(res.stance[1:] == contacts[1:])           # pinned exactly while the human foot is in contact
    # the robot follows: pelvis travels with the (scaled) human and the hands stay near their targets
    human_travel = np.linalg.norm(clip['qpos'][-1, :2] - clip['qpos'][0, :2])
    robot_travel = np.linalg.norm(res.qpos[-1, :2] - res.qpos[0, :2])
    assert human_travel > 1.0 and robot_travel == pytest.approx(rt.leg_scale * human_travel, rel=0.1)
    assert np.median(res.effector_error[:, 2:]) < 0.04
    # the picture: humanoid beside the robot (what physguide data show --robot draws)
    import cv2
    from physguide_bringup.datatools import show_robot
    files = show_robot(out / 'clips' / f'{WALK}.npz', out, out / 'show' / 'walk_g1', robot='g1', frames=2,
                       video=False)
    strip = cv2.imread(str(files[0]))
    assert strip.shape == (2 * 320, 640, 3) and strip[:, 320:].std() > 5 and files[1].stat().st_size > 10_000
    # NaN input is refused, not passed on
    from physguide_physics.robot.mapping import RobotRetargetError
    bad = clip['qpos'][0].astype(np.float64)
    bad[10] = np.nan
    with pytest.raises(RobotRetargetError, match='NaN'):
        rt.step(bad)
