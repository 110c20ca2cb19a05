"""Retargeting a real clip onto its fitted humanoid: error bound, floor, contacts, limits."""

import numpy as np
import pytest

from physguide_physics.humanoid import BodyDims, build_humanoid
from physguide_physics.mocap.bvh import read_bvh
from physguide_physics.mocap.rigs import resample, to_canonical
from physguide_physics.retarget import Retargeter
from physguide_physics.rotations import sixd_to_matrix
from physguide_physics.skeleton import JOINTS

pytest.importorskip('mujoco')


@pytest.fixture(scope='module')
def walk(mocap_dir):
    canon = to_canonical(read_bvh(mocap_dir / 'TMoCo_InverseKinematics' / 'bvh' / '02_01.bvh'))
    pos = resample(canon.positions, canon.fps, 30.0)
    hum = build_humanoid(BodyDims.fit(pos, canon.height_m))
    solver = Retargeter(hum)
    return pos, hum, solver, solver.retarget(pos, 30.0)


def test_walk_retargets_within_a_centimetre(walk):
    pos, hum, solver, res = walk
    assert res.error.mean() < 0.01, f'mean {res.error.mean() * 1000:.1f} mm'
    assert res.error.max() < 0.03, f'max {res.error.max() * 1000:.1f} mm'
    assert np.all(np.isfinite(res.qpos))


def test_hinges_stay_within_their_ranges(walk):
    _, _, solver, res = walk
    q = res.qpos[:, 7:]
    assert np.all(q >= solver._lo - 1e-9) and np.all(q <= solver._hi + 1e-9)
    quat = res.qpos[:, 3:7]
    np.testing.assert_allclose(np.linalg.norm(quat, axis=1), 1.0, atol=1e-9)


def test_stance_foot_on_the_floor_and_walking_contacts(walk):
    _, _, _, res = walk
    lowest = res.sole_height.min(axis=1)
    stance = res.contacts.any(axis=1)
    assert stance.mean() > 0.8                          # walking: a foot is down most of the time
    assert np.all(res.contacts.sum(axis=0) > 5)         # each foot has stance phases
    assert abs(np.median(lowest[stance])) < 0.01        # the stance sole rests on z = 0
    assert lowest.min() > -0.03                         # no deep ground penetration
    assert res.below_floor == 0.0                       # one floor level: no still foot under it


def test_stance_soles_are_flat(walk):
    """The fitted foot keeps the data's ankle-to-toe descent of a flat foot: in the walk's stance
    frames the sole is level (it stood 10 to 30 degrees toes-down when the foot's rest pose was
    the average ankle angle)."""
    import mujoco
    _, hum, _, res = walk
    model = hum.model()
    data = mujoco.MjData(model)
    pitch = []
    for side, body in enumerate(('left_ankle', 'right_ankle')):
        bid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, body)
        for f in np.flatnonzero(res.contacts[:, side]):
            data.qpos[:] = res.qpos[f]
            mujoco.mj_kinematics(model, data)
            pitch.append(np.degrees(np.arcsin(-data.xmat[bid].reshape(3, 3)[2, 0])))   # toes down: +
    assert len(pitch) > 20
    assert abs(np.median(pitch)) < 4.0, f'stance sole pitch median {np.median(pitch):.1f} deg'


def test_rotations_6d_rebuild_the_joint_positions(walk):
    _, hum, solver, res = walk
    rot = sixd_to_matrix(res.rotations_6d)              # (F, 24, 3, 3)
    np.testing.assert_allclose(np.linalg.det(rot), 1.0, atol=1e-6)
    # the pelvis's world rotation equals the root quaternion's
    from physguide_physics.rotations import quat_to_matrix
    np.testing.assert_allclose(rot[:, 0], quat_to_matrix(res.qpos[:, 3:7]), atol=1e-6)
    assert res.joints.shape == (len(res.qpos), len(JOINTS), 3)


def test_level_floor_recovers_a_tilt_and_ignores_foot_spacing():
    from physguide_physics.retarget import IKConfig, level_floor
    fps, n = 30.0, 240
    t = np.arange(n) / fps
    targets = np.zeros((n, len(JOINTS), 3))
    # feet alternate: each stands still for 0.5 s, steps 0.6 m along x; floor rises 2 cm per metre
    for side, (ankle, toe, y) in enumerate((('left_ankle', 'left_foot', 0.1), ('right_ankle', 'right_foot', -0.1))):
        step = np.floor((t + 0.5 * side) / 1.0)
        x = 0.6 * step + 0.3 * side
        lift = 0.1 * np.clip(np.sin(np.pi * ((t + 0.5 * side) % 1.0 - 0.5) / 0.5), 0, None)
        floor = 0.02 * x + 0.01 * y * 0          # no lateral tilt
        targets[:, JOINTS.index(ankle)] = np.column_stack([x, np.full(n, y), floor + 0.08 + lift])
        targets[:, JOINTS.index(toe)] = np.column_stack([x + 0.12, np.full(n, y + 0.02 * side), floor + 0.02 + lift])
    out, (a, b, c) = level_floor(targets, fps, IKConfig())
    assert b == pytest.approx(0.02, abs=0.004)
    assert abs(c) < 0.004                      # 20 cm between the feet is not a lateral slope
    toe_z = out[:, JOINTS.index('left_foot'), 2]
    still = np.abs(np.gradient(toe_z)) < 1e-9
    assert np.ptp(toe_z[still]) < 0.01       # after levelling the stance toe stays at one height


def test_a_still_foot_deep_below_the_floor_is_no_floor_contact():
    from physguide_physics.retarget import IKConfig, _contact_labels
    cfg = IKConfig()
    n = 30
    joints = np.zeros((n, len(JOINTS), 3))           # still feet (no horizontal speed)
    soles = np.zeros((n, 2))
    soles[:10, 0] = -0.02                            # mocap feet a little into the floor: contact
    soles[10:20, 0] = -0.5                           # standing on a lower level: not the floor
    soles[20:, 0] = 0.2                              # lifted
    soles[:, 1] = np.linspace(0.0, 0.1, n)
    contacts, below = _contact_labels(soles, joints, 30.0, cfg)
    assert contacts[:10, 0].all() and not contacts[10:, 0].any()
    assert below[10:20, 0].all() and below.sum() == 10
    assert contacts[:, 1].tolist() == (soles[:, 1] < cfg.contact_height).tolist()
    # moving feet are no contact at any height
    joints[:, JOINTS.index('left_ankle'), 0] = joints[:, JOINTS.index('left_foot'), 0] = np.arange(n) * 0.05
    contacts, below = _contact_labels(soles, joints, 30.0, cfg)
    assert not contacts[:, 0].any() and not below[:, 0].any()
