import numpy as np
import pytest

from physguide_physics.skeleton import (JOINTS, NUM_JOINTS, PARENTS, SkeletonError, bone_lengths,
                                        children, forward_positions, joint_index)


def _rot_z(a):
    c, s = np.cos(a), np.sin(a)
    return np.array([[c, -s, 0], [s, c, 0], [0, 0, 1.0]])


def test_tree_is_rooted_and_topologically_ordered():
    assert NUM_JOINTS == 24 and PARENTS[0] == -1
    assert all(0 <= p < j for j, p in enumerate(PARENTS) if j > 0)
    assert set(children(joint_index('spine3'))) == {joint_index(n) for n in ('neck', 'left_collar', 'right_collar')}


def test_unknown_joint_lists_names():
    with pytest.raises(SkeletonError, match='pelvis'):
        joint_index('hips')


def test_forward_positions_known_answer():
    rot = np.tile(np.eye(3), (NUM_JOINTS, 1, 1))
    off = np.zeros((NUM_JOINTS, 3))
    off[:, 0] = 0.1                     # every bone 10 cm along the parent's x
    root = np.array([0.0, 0.0, 1.0])
    pos = forward_positions(rot, off, root)
    # left_ankle: pelvis -> left_hip -> left_knee -> left_ankle = 3 bones
    np.testing.assert_allclose(pos[joint_index('left_ankle')], [0.3, 0, 1.0])
    # a 90 degree turn of the pelvis turns every child bone onto +y
    rot[0] = _rot_z(np.pi / 2)
    pos = forward_positions(rot, off, root)
    np.testing.assert_allclose(pos[joint_index('left_knee')], [0, 0.2, 1.0], atol=1e-12)
    # rotating the left hip only moves the joints below it
    rot[0] = np.eye(3)
    rot[joint_index('left_hip')] = _rot_z(np.pi / 2)
    pos = forward_positions(rot, off, root)
    np.testing.assert_allclose(pos[joint_index('left_knee')], [0.1, 0.1, 1.0], atol=1e-12)
    np.testing.assert_allclose(pos[joint_index('right_knee')], [0.2, 0, 1.0], atol=1e-12)


def test_bone_lengths_recover_offsets():
    rng = np.random.default_rng(1)
    off = rng.uniform(0.05, 0.4, (NUM_JOINTS, 3))
    rot = np.tile(np.eye(3), (NUM_JOINTS, 1, 1))
    pos = forward_positions(rot, off, np.zeros(3))
    lengths = bone_lengths(pos[None].repeat(3, axis=0))
    np.testing.assert_allclose(lengths[1:], np.linalg.norm(off[1:], axis=1))
    assert lengths[0] == 0 and len(lengths) == len(JOINTS)
    with pytest.raises(SkeletonError):
        bone_lengths(np.zeros((10, 3)))
