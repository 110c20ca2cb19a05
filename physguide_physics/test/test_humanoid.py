"""The generated humanoid: loads in MuJoCo, stands on the floor, URDF twin matches."""

import xml.etree.ElementTree as ET

import numpy as np
import pytest

from physguide_physics.humanoid import (COCO17_SITES, BodyDims, HumanoidError, build_humanoid, coco17_site_ids,
                                       foot_descent, hinge_names, mirror_qpos)
from physguide_physics.skeleton import JOINTS, twin_name

mujoco = pytest.importorskip('mujoco')


@pytest.mark.parametrize('height', [1.1, 2.0])
def test_standing_pose_settles_on_the_floor(height):
    hum = build_humanoid(BodyDims.standard(height))
    model = hum.model()
    data = mujoco.MjData(model)
    data.qpos[:] = hum.rest_qpos()
    data.ctrl[:] = 0.0            # servos hold the rest pose
    worst = 0.0
    for step in range(int(1.5 / model.opt.timestep)):
        mujoco.mj_step(model, data)
        if step * model.opt.timestep > 0.3:
            worst = max([worst] + [-data.contact[i].dist for i in range(data.ncon)])
    assert np.all(np.isfinite(data.qpos))
    assert worst < 0.005, f'penetration {worst * 1000:.1f} mm'
    assert abs(data.qpos[2] - hum.standing_height) < 0.02 * height     # still standing
    feet = {mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_GEOM, data.contact[i].geom2) for i in range(data.ncon)}
    assert feet <= {'left_ankle_geom', 'right_ankle_geom', 'left_foot_geom', 'right_foot_geom'} and feet
    assert model.body_subtreemass[1] == pytest.approx(hum.dims.mass, rel=1e-6)


def test_urdf_twin_has_the_same_joints_and_axes():
    hum = build_humanoid(BodyDims.standard(1.75))
    model = hum.model()
    robot = ET.fromstring(hum.urdf.split('?>', 1)[1])
    urdf = {j.get('name'): j for j in robot.iter('joint') if j.get('type') == 'revolute'}
    assert sorted(urdf) == sorted(hinge_names()) and list(hum.hinges) == hinge_names()
    for name in hum.hinges:
        jid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, name)
        axis = np.array([float(v) for v in urdf[name].find('axis').get('xyz').split()])
        np.testing.assert_allclose(axis, model.jnt_axis[jid], atol=1e-9)
        lim = urdf[name].find('limit')
        np.testing.assert_allclose([float(lim.get('lower')), float(lim.get('upper'))], model.jnt_range[jid], atol=1e-5)
    links = {link.get('name') for link in robot.iter('link')}
    assert {'pelvis', 'head', 'left_foot', 'right_hand'} <= links


def test_left_and_right_mirror():
    hum = build_humanoid(BodyDims.standard(1.75))
    model = hum.model()
    for name in hum.hinges:
        if not name.startswith('left_'):
            continue
        a = model.jnt_axis[mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, name)]
        b = model.jnt_axis[mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, name.replace('left_', 'right_'))]
        np.testing.assert_allclose(b, [-a[0], a[1], -a[2]])


def test_the_mirror_twin_of_a_pose_is_its_reflection():
    """Random poses inside the joint ranges of a fitted (not template) body, reflected with
    mirror_qpos: every body and every COCO-17 site of the twin lies where its own twin's lies,
    reflected about the world's xz plane, to a micrometre; the twin stays inside the ranges and
    reflecting twice is the identity."""
    dims = BodyDims.standard(1.62)
    rng = np.random.default_rng(3)
    rest = dims.rest_positions()
    fitted = BodyDims.fit((rest + rng.normal(0, 0.01, rest.shape))[None].repeat(4, axis=0), 1.62)
    model = build_humanoid(fitted).model()
    data = mujoco.MjData(model)
    lo, hi = model.jnt_range[1:, 0], model.jnt_range[1:, 1]
    q = np.zeros((20, model.nq))
    q[:, :3] = rng.uniform(-2.0, 2.0, (20, 3))
    quat = rng.normal(size=(20, 4))
    q[:, 3:7] = quat / np.linalg.norm(quat, axis=1, keepdims=True)
    q[:, 7:] = rng.uniform(lo, hi, (20, len(lo)))
    twin = mirror_qpos(model, q)
    np.testing.assert_allclose(mirror_qpos(model, twin), q, atol=1e-15)
    assert np.all(twin[:, 7:] >= lo - 1e-12) and np.all(twin[:, 7:] <= hi + 1e-12)
    bodies = [model.body(b).name for b in range(1, model.nbody)]
    body_twin = [bodies.index(twin_name(b)) for b in bodies]
    sites = coco17_site_ids(model)
    site_twin = [COCO17_SITES.index(twin_name(k)) for k in COCO17_SITES]
    reflect = np.array([1.0, -1.0, 1.0])

    def positions(qpos):
        data.qpos[:] = qpos
        mujoco.mj_kinematics(model, data)
        return data.xpos[1:].copy(), data.site_xpos[sites].copy()

    worst = 0.0
    for a, b in zip(q, twin):
        xa, sa = positions(a)
        xb, sb = positions(b)
        worst = max(worst, np.abs(xb - xa[body_twin] * reflect).max(), np.abs(sb - sa[site_twin] * reflect).max())
        assert np.abs(xb - xa).max() > 0.05                         # the twin is another pose
    assert worst < 1e-6, f'{worst * 1e3:.2e} mm'
    with pytest.raises(HumanoidError):
        mirror_qpos(model, q[:, :-1])


def test_fit_recovers_bone_lengths_and_rejects_bad_input():
    dims = BodyDims.standard(1.6)
    rest = dims.rest_positions()
    fitted = BodyDims.fit(rest[None].repeat(4, axis=0), 1.6)
    for joint, off in dims.offsets.items():
        assert np.linalg.norm(fitted.offsets[joint]) == pytest.approx(np.linalg.norm(off), rel=1e-6), joint
    with pytest.raises(HumanoidError):
        BodyDims.fit(np.zeros((3, 10, 3)), 1.6)
    with pytest.raises(HumanoidError):
        BodyDims.standard(4.0)


def test_fitted_foot_descends_as_the_data_s_flat_foot():
    """The foot offset takes the ankle-to-toe descent of the frames in which a foot is still;
    a data set whose feet never stand still keeps the template's; the sole stays flat at rest."""
    dims = BodyDims.standard(1.7)
    rest = dims.rest_positions()
    frames = np.repeat(rest[None], 40, axis=0)
    length = np.linalg.norm(dims.offset('left_foot'))
    for side in ('left', 'right'):               # the data's foot: 15 degrees down from the ankle
        a, t = JOINTS.index(f'{side}_ankle'), JOINTS.index(f'{side}_foot')
        frames[:, t] = frames[:, a] + length * np.array([np.cos(np.radians(15)), 0.0, -np.sin(np.radians(15))])
    frames[:20, :, 0] += 0.05 * np.arange(20)[:, None]           # half the frames walking (moving)
    assert np.degrees(foot_descent(frames)) == pytest.approx(15.0, abs=0.01)
    fitted = BodyDims.fit(frames, 1.7)
    off = fitted.offset('left_foot')
    assert np.degrees(np.arctan2(-off[2], off[0])) == pytest.approx(15.0, abs=0.01)
    assert off[1] == 0.0 and np.linalg.norm(off) == pytest.approx(length, rel=1e-6)
    moving = frames.copy()
    moving[:, :, 0] += 0.05 * np.arange(40)[:, None]
    template = dims.offset('left_foot')
    assert foot_descent(moving) == pytest.approx(np.arctan2(-template[2], template[0]))
    # flat at rest: the fitted body's rest pose stands on the whole sole (heel and toe at z = 0)
    hum = build_humanoid(fitted)
    model = hum.model()
    data = mujoco.MjData(model)
    data.qpos[:] = hum.rest_qpos()
    mujoco.mj_kinematics(model, data)
    bid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, 'left_ankle')
    assert abs(data.xmat[bid].reshape(3, 3)[2, 0]) < 1e-9


def test_a_tall_foot_keeps_its_ankle_height_through_the_body_file():
    """A skeleton whose ankle sits higher above its toe than the template's foot allows gets a taller
    foot, and the body file carries it (older files without it read as the standard proportion)."""
    from physguide_physics.body import body_from_dict, body_difference, body_to_dict
    dims = BodyDims.standard(1.6)
    frames = np.repeat(dims.rest_positions()[None], 30, axis=0)
    for side in ('left', 'right'):               # ankle 75 mm above the toe joint, 110 mm in front
        a, t = JOINTS.index(f'{side}_ankle'), JOINTS.index(f'{side}_foot')
        frames[:, t] = frames[:, a] + np.array([0.11, 0.0, -0.075])
    fitted = BodyDims.fit(frames, 1.6)
    assert fitted.ankle_height == pytest.approx(0.075 + 0.008 * 1.6)
    assert dims.ankle is None and dims.ankle_height == pytest.approx(0.039 * 1.6)
    back = body_from_dict(body_to_dict(fitted))
    assert back.ankle_height == pytest.approx(fitted.ankle_height) and body_difference(back, fitted) < 1e-12
    old = body_to_dict(fitted)
    old.pop('ankle')
    assert body_difference(body_from_dict(old), fitted) == pytest.approx(fitted.ankle_height - 0.039 * 1.6)
    hum = build_humanoid(fitted)                 # rest pose: the sole on the floor, the ankle that high
    model = hum.model()
    data = mujoco.MjData(model)
    data.qpos[:] = hum.rest_qpos()
    mujoco.mj_kinematics(model, data)
    bid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, 'left_ankle')
    assert data.xpos[bid][2] == pytest.approx(fitted.ankle_height, abs=1e-6)


def test_hinge_names_follow_qpos_and_actuator_order():
    hum = build_humanoid(BodyDims.standard(1.75))
    model = hum.model()
    names = [mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_JOINT, j) for j in range(1, model.njnt)]
    assert names == list(hum.hinges) == hinge_names()
    assert list(model.jnt_qposadr[1:]) == list(range(7, model.nq))
    assert list(model.actuator_trnid[:, 0]) == list(range(1, model.njnt))
    acts = [mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_ACTUATOR, a) for a in range(model.nu)]
    assert acts == names
    # each actuator's force limit is its own joint's strength
    knee = names.index('left_knee_y')
    wrist = names.index('left_wrist_x')
    assert model.actuator_forcerange[knee, 1] > 5 * model.actuator_forcerange[wrist, 1]


def test_keypoint_sites_sit_where_detectors_put_the_keypoints():
    """Hips outside and in front of the hip joints (on the pelvis), shoulders outside the shoulder
    joints (on the collars), ankles above the ankle joints (on the shanks), mirrored right to left;
    elbows, wrists and knees at the joint centres."""
    from physguide_physics.humanoid import COCO17_SITES, KEYPOINT_OFFSETS, coco17_site_ids
    from physguide_physics.skeleton import JOINTS
    h = 1.8
    hum = build_humanoid(BodyDims.standard(h))
    model, data = hum.model(), None
    data = mujoco.MjData(model)
    data.qpos[:] = hum.rest_qpos()
    mujoco.mj_kinematics(model, data)
    ids = coco17_site_ids(model)
    kp = {k: data.site_xpos[i].copy() for k, i in zip(COCO17_SITES, ids)}
    centre = {j: data.site_xpos[mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SITE, f'site_{j}')].copy()
              for j in JOINTS}
    for side, sign in (('left', 1.0), ('right', -1.0)):
        for joint in ('hip', 'shoulder', 'ankle'):
            off = np.asarray(KEYPOINT_OFFSETS[f'left_{joint}'][1]) * h * [1.0, sign, 1.0]
            np.testing.assert_allclose(kp[f'{side}_{joint}'] - centre[f'{side}_{joint}'], off, atol=1e-9)
        d_hip = kp[f'{side}_hip'] - centre[f'{side}_hip']
        assert d_hip[0] > 0.015 and sign * d_hip[1] > 0.015        # in front and outside
        assert kp[f'{side}_ankle'][2] - centre[f'{side}_ankle'][2] > 0.015
        for joint in ('elbow', 'wrist', 'knee'):
            np.testing.assert_allclose(kp[f'{side}_{joint}'], centre[f'{side}_{joint}'], atol=1e-12)
    assert kp['left_hip'][1] - kp['right_hip'][1] > centre['left_hip'][1] - centre['right_hip'][1]

    # the hip keypoint rides on the pelvis: flexing the thigh leaves it where it was
    before = kp['left_hip']
    data.qpos[model.jnt_qposadr[mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, 'left_hip_y')]] = 1.2
    mujoco.mj_kinematics(model, data)
    np.testing.assert_allclose(data.site_xpos[ids[COCO17_SITES.index('left_hip')]], before, atol=1e-12)
    assert np.linalg.norm(data.site_xpos[ids[COCO17_SITES.index('left_knee')]] - kp['left_knee']) > 0.1

    # a body file written before the keypoint sites existed: its joint sites stand in
    import re
    old = mujoco.MjModel.from_xml_string(re.sub(r'<site name="kp_[^"]*"[^>]*/>', '', hum.mjcf))
    old_ids = coco17_site_ids(old)
    name = lambda m, i: mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_SITE, i)
    assert [name(old, i) for i in old_ids][11:13] == ['site_left_hip', 'site_right_hip']
    assert [name(model, i) for i in ids][11:13] == ['kp_left_hip', 'kp_right_hip']


def test_the_lowest_point_of_all_geoms_at_once_is_the_lowest_of_each():
    import mujoco
    from physguide_physics.humanoid import LowestPoint, geom_lowest_z
    hum = build_humanoid(BodyDims.standard(1.7))
    m = hum.model()
    d = mujoco.MjData(m)
    floor = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, 'floor')
    geoms = np.array([g for g in range(m.ngeom) if g != floor])
    kinds = set(int(k) for k in m.geom_type[geoms])
    assert {int(mujoco.mjtGeom.mjGEOM_BOX), int(mujoco.mjtGeom.mjGEOM_CAPSULE)} <= kinds
    rng = np.random.default_rng(0)
    lowest = LowestPoint(m, geoms)
    feet = LowestPoint(m, geoms[m.geom_type[geoms] == mujoco.mjtGeom.mjGEOM_BOX])
    z, row2, one = [], [], []
    for _ in range(200):                     # random poses, tumbled and lifted
        d.qpos[:] = hum.rest_qpos()
        d.qpos[7:] += 0.8 * rng.standard_normal(m.nq - 7)
        q = rng.standard_normal(4)
        d.qpos[3:7] = q / np.linalg.norm(q)
        d.qpos[2] = rng.uniform(0.0, 2.0)
        mujoco.mj_kinematics(m, d)
        each = {g: geom_lowest_z(m, d, g) for g in geoms}
        assert lowest(d) == min(each.values())
        assert feet(d) == min(each[g] for g in feet.geoms)
        z.append(d.geom_xpos[geoms, 2].copy())
        row2.append(d.geom_xmat[geoms, 6:9].copy())
        one.append(lowest(d))
    # all the poses in one call: the same values, to the last bit
    assert lowest.of_states(np.array(z), np.array(row2)).tolist() == one
