"""The generated humanoid: loads in MuJoCo, stands on the floor, URDF twin matches."""

import xml.etree.ElementTree as ET

import numpy as np
import pytest

from physguide_physics.humanoid import BodyDims, HumanoidError, build_humanoid, hinge_names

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
