"""The motion representation the networks see, and its conversions (ROS-free; numpy and mujoco).

One frame of motion is a vector x of :data:`MOTION_DIM` = 136 values, in the camera's optical
frame (x right, y down, z forward) so that it is what an image determines:

======== ===== ==============================================================================
slice    size  meaning
======== ===== ==============================================================================
0:3      3     pelvis position as (X / Z, Y / Z, log Z): its normalized image coordinates and
               log depth (CLIFF-style: recoverable from the person's box and the focal length)
3:9      6     pelvis orientation in the camera frame, 6D (first two matrix columns)
9:135    126   local rotation of each of the 21 hinged bodies (tree order, see
               :func:`physguide_physics.humanoid.tree_order`), 6D, relative to the parent
135      1     body scale: height / 1.75 m (constant over a window)
======== ===== ==============================================================================

:class:`MotionCodec` converts between x and the humanoid's generalized coordinates qpos in the
world (what the tracker takes): the hinge angles of a body are recovered from its rotation
matrix as intrinsic x-y-z angles (each body's hinges are about its own x, y, z axes in that
order, some of them mirrored or absent); of the two solutions of a three-hinge body, the one
nearer its joint ranges wins; angles are clipped to the ranges.

:class:`physguide_physics.camera.Camera` is the camera (pinhole, pose in the world: z up, floor
at z = 0); :func:`camera_from_info` builds one from CameraInfo fields and a pose, and
:func:`camera_pose_from_parameters` gives the pose from a height, pitch and roll.
"""

from __future__ import annotations

import math

import numpy as np

from physguide_physics.humanoid import Humanoid, coco17_site_ids, hinges_of, tree_order
from physguide_physics.rotations import matrix_to_6d, matrix_to_quat, quat_to_matrix, sixd_to_matrix
from physguide_physics.skeleton import JOINTS
from physguide_physics.camera import Camera

#: Reference height of body scale 1.
REFERENCE_HEIGHT = 1.75
#: Bodies with hinges, in qpos order (tree order without the pelvis).
HINGED_BODIES = tuple(tree_order()[1:])
ROOT_POS = slice(0, 3)
ROOT_ROT = slice(3, 9)
LOCAL_ROT = slice(9, 9 + 6 * len(HINGED_BODIES))
SCALE = 9 + 6 * len(HINGED_BODIES)
MOTION_DIM = SCALE + 1


class MotionError(ValueError):
    """Motion arrays of the wrong shape or content."""


def camera_from_info(info: dict, rotation: np.ndarray, position: np.ndarray) -> Camera:
    """A camera from CameraInfo fields (``k`` row-major 3x3, ``width``, ``height``) and its pose."""
    k = np.asarray(info.get('k', ()), dtype=np.float64)
    if k.size != 9 or not np.isfinite(k).all():
        raise MotionError('camera_info has no finite 3x3 K matrix')
    k = k.reshape(3, 3)
    fx, fy, cx, cy = k[0, 0], k[1, 1], k[0, 2], k[1, 2]
    if not (fx > 0 and fy > 0):
        raise MotionError(f'camera_info focal lengths must be positive, got fx={fx} fy={fy}')
    return Camera(int(info.get('width', 0)), int(info.get('height', 0)), float(fx), float(fy),
                  float(cx), float(cy), np.asarray(rotation, float), np.asarray(position, float))


def camera_pose_from_parameters(height: float, pitch_deg: float = 0.0, roll_deg: float = 0.0,
                                yaw_deg: float = 0.0) -> tuple[np.ndarray, np.ndarray]:
    """World -> camera rotation and camera position for a camera ``height`` m above the floor at
    the world's x-y origin, looking along world +x turned by ``yaw_deg`` (left positive), pitched
    down by ``pitch_deg`` and rolled by ``roll_deg`` (clockwise in the image positive)."""
    yaw, pitch, roll = np.deg2rad([yaw_deg, pitch_deg, roll_deg])
    # optical axes in the world for yaw = pitch = roll = 0: z forward = +x, x right = -y, y down = -z
    base = np.array([[0.0, -1.0, 0.0], [0.0, 0.0, -1.0], [1.0, 0.0, 0.0]])   # rows: cam axes in world
    cz, sz = math.cos(yaw), math.sin(yaw)
    r_yaw = np.array([[cz, -sz, 0], [sz, cz, 0], [0, 0, 1.0]])              # about world z
    cp, sp = math.cos(pitch), math.sin(pitch)
    r_pitch = np.array([[1.0, 0, 0], [0, cp, -sp], [0, sp, cp]])            # about camera x (down +)
    cr, sr = math.cos(roll), math.sin(roll)
    r_roll = np.array([[cr, -sr, 0], [sr, cr, 0], [0, 0, 1.0]])             # about camera z
    rot = r_roll @ r_pitch @ base @ r_yaw.T
    return rot, np.array([0.0, 0.0, float(height)])


def camera_pose_from_extrinsics(rotation, translation) -> tuple[np.ndarray, np.ndarray] | None:
    """World -> camera rotation and camera position from OpenCV-style extrinsics
    (``x_cam = R x_world + t``, world z up): ``rotation`` a Rodrigues vector (3 values), a quaternion
    w x y z (4) or a row-major matrix (9); ``translation`` 3 values. None when neither is given
    (empty or the single placeholder 0.0); MotionError for other sizes or a matrix that is not a
    rotation."""
    r = np.asarray(rotation, dtype=np.float64).ravel()
    t = np.asarray(translation, dtype=np.float64).ravel()
    given = lambda a: a.size > 1  # noqa: E731
    if not given(r) and not given(t):
        return None
    if not given(r) or t.size != 3:
        raise MotionError(f'camera extrinsics need a rotation (3, 4 or 9 values) and a translation (3 values); got '
                          f'{r.size} and {t.size} values')
    if not (np.isfinite(r).all() and np.isfinite(t).all()):
        raise MotionError('camera extrinsics must be finite')
    if r.size == 3:
        from physguide_physics.rotations import rotvec_to_matrix
        rot = rotvec_to_matrix(r)
    elif r.size == 4:
        from physguide_physics.rotations import quat_to_matrix
        if np.linalg.norm(r) < 1e-9:
            raise MotionError('camera rotation quaternion is zero')
        rot = quat_to_matrix(r / np.linalg.norm(r))
    elif r.size == 9:
        rot = r.reshape(3, 3)
        if not (np.allclose(rot @ rot.T, np.eye(3), atol=1e-4) and np.linalg.det(rot) > 0):
            raise MotionError('camera rotation matrix is not a rotation (orthonormal, determinant 1)')
    else:
        raise MotionError(f'camera rotation: give 3 (Rodrigues), 4 (quaternion w x y z) or 9 values, not {r.size}')
    return rot, -rot.T @ t


class MotionCodec:
    """x <-> world qpos for one humanoid (see the module docstring for the layout of x)."""

    def __init__(self, humanoid: Humanoid):
        self.humanoid = humanoid
        self.nq = 7 + len(humanoid.hinges)
        self._bodies = []            # (first qpos index, [(axis index, sign)], lo (n,), hi (n,))
        col = 7
        for body in HINGED_BODIES:
            spec = hinges_of(body)
            axes = []
            for _, axis, _, _ in spec:
                k = int(np.argmax(np.abs(axis)))
                axes.append((k, float(np.sign(axis[k]))))
            lo = np.deg2rad([h[2] for h in spec])
            hi = np.deg2rad([h[3] for h in spec])
            self._bodies.append((col, axes, lo, hi))
            col += len(spec)
        if col != self.nq:
            raise MotionError(f'humanoid has {self.nq - 7} hinges, the codec expects {col - 7}')
        self.scale = humanoid.dims.height / REFERENCE_HEIGHT
        # the bodies grouped by hinge layout, so that decode solves each layout for all at once:
        # layout (axis indices) -> (body indices, qpos columns (B, k), signs, lo, hi (B, k))
        groups: dict = {}
        for b, (col, axes, lo, hi) in enumerate(self._bodies):
            groups.setdefault(tuple(k for k, _ in axes), []).append(b)
        self._layouts = []
        for ks, bodies in groups.items():
            cols = np.array([[self._bodies[b][0] + i for i in range(len(ks))] for b in bodies])
            signs = np.array([[sg for _, sg in self._bodies[b][1]] for b in bodies])
            lo = np.array([self._bodies[b][2] for b in bodies])
            hi = np.array([self._bodies[b][3] for b in bodies])
            self._layouts.append((list(ks), np.array(bodies), cols, signs, lo, hi))

    # -- qpos -> x --------------------------------------------------------------------------
    def local_rotations(self, qpos: np.ndarray) -> np.ndarray:
        """(N, nq) -> (N, 21, 3, 3) local rotation of each hinged body."""
        n = len(qpos)
        out = np.tile(np.eye(3), (n, len(HINGED_BODIES), 1, 1))
        for ks, bodies, cols, signs, _, _ in self._layouts:
            rot = np.tile(np.eye(3), (n, len(bodies), 1, 1))
            for i, k in enumerate(ks):
                rot = rot @ _axis_rotation(k, signs[:, i] * qpos[:, cols[:, i]])
            out[:, bodies] = rot
        return out

    def encode(self, qpos: np.ndarray, camera: Camera, scale: float | None = None) -> np.ndarray:
        """(N, nq) world qpos -> (N, MOTION_DIM) x in ``camera``'s frame."""
        qpos = np.asarray(qpos, dtype=np.float64)
        if qpos.ndim != 2 or qpos.shape[1] != self.nq:
            raise MotionError(f'qpos must be (N, {self.nq}), got {qpos.shape}')
        n = len(qpos)
        x = np.empty((n, MOTION_DIM))
        pc = camera.to_camera(qpos[:, :3])
        z = np.maximum(pc[:, 2], 1e-3)
        x[:, 0], x[:, 1], x[:, 2] = pc[:, 0] / z, pc[:, 1] / z, np.log(z)
        x[:, ROOT_ROT] = matrix_to_6d(camera.rotation @ quat_to_matrix(qpos[:, 3:7]))
        x[:, LOCAL_ROT] = matrix_to_6d(self.local_rotations(qpos)).reshape(n, -1)
        x[:, SCALE] = self.scale if scale is None else scale
        return x

    # -- x -> qpos --------------------------------------------------------------------------
    def decode(self, x: np.ndarray, camera: Camera) -> np.ndarray:
        """(N, MOTION_DIM) x -> (N, nq) world qpos of this humanoid (angles within their ranges)."""
        x = np.asarray(x, dtype=np.float64)
        if x.ndim != 2 or x.shape[1] != MOTION_DIM:
            raise MotionError(f'motion must be (N, {MOTION_DIM}), got {x.shape}')
        n = len(x)
        q = np.zeros((n, self.nq))
        z = np.exp(np.clip(x[:, 2], -3.0, 5.0))
        pc = np.stack([x[:, 0] * z, x[:, 1] * z, z], -1)
        q[:, :3] = camera.to_world(pc)
        q[:, 3:7] = matrix_to_quat(camera.rotation.T @ sixd_to_matrix(x[:, ROOT_ROT]))
        local = sixd_to_matrix(x[:, LOCAL_ROT].reshape(n, len(HINGED_BODIES), 6))
        for ks, bodies, cols, signs, lo, hi in self._layouts:
            q[:, cols] = _hinge_angles(local[:, bodies], ks, signs, lo, hi)
        return q


def _axis_rotation(k: int, angle: np.ndarray) -> np.ndarray:
    """(N,) angles about axis k (0 x, 1 y, 2 z) -> (N, 3, 3)."""
    c, s = np.cos(angle), np.sin(angle)
    out = np.zeros(angle.shape + (3, 3))
    i, j = [(1, 2), (2, 0), (0, 1)][k]
    out[..., k, k] = 1.0
    out[..., i, i] = c
    out[..., j, j] = c
    out[..., i, j] = -s
    out[..., j, i] = s
    return out


def _hinge_angles(rot: np.ndarray, ks: list, signs: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    """(N, B, 3, 3) local rotations of B bodies of one hinge layout ``ks`` (axis indices,
    intrinsic x-y-z, subsets) -> (N, B, len(ks)) hinge angles; ``signs``, ``lo``, ``hi``: (B, len(ks))."""
    mid = 0.5 * (lo + hi)

    def joint(euler):            # euler angles -> hinge angles, the 2 pi turn nearest mid-range
        j = euler * signs
        return j + 2 * np.pi * np.round((mid - j) / (2 * np.pi))

    def violation(j):
        return np.sum(np.maximum(lo - j, 0) + np.maximum(j - hi, 0), axis=-1)
    r = rot
    if ks == [1]:                                      # pure y (knee, elbow, toes)
        ang = joint(np.arctan2(r[..., 0, 2], r[..., 2, 2])[..., None])
    elif ks == [0, 1]:                                 # x then y (wrist)
        a = np.arctan2(-r[..., 1, 2], r[..., 2, 2])
        b = np.arctan2(r[..., 0, 2], np.hypot(r[..., 1, 2], r[..., 2, 2]))
        ang = joint(np.stack([a, b], -1))
    elif ks == [0, 1, 2]:
        b1 = np.arcsin(np.clip(r[..., 0, 2], -1.0, 1.0))
        a1 = np.arctan2(-r[..., 1, 2], r[..., 2, 2])
        g1 = np.arctan2(-r[..., 0, 1], r[..., 0, 0])
        j1 = joint(np.stack([a1, b1, g1], -1))
        j2 = joint(np.stack([a1 + np.pi, np.pi - b1, g1 + np.pi], -1))
        v1, v2 = violation(j1), violation(j2)
        use2 = v2 < v1 - 1e-9
        # both inside the ranges (possible where ranges span more than 180 degrees, e.g. the
        # shoulder): take the one nearer the previous frame's, so the servos never swing across
        both = (v1 < 1e-9) & (v2 < 1e-9)
        for f in np.flatnonzero(both[1:].any(axis=1)) + 1:
            prev = np.where(use2[f - 1][:, None], j2[f - 1], j1[f - 1])
            nearer2 = np.abs(j2[f] - prev).sum(axis=-1) < np.abs(j1[f] - prev).sum(axis=-1)
            use2[f] = np.where(both[f], nearer2, use2[f])
        ang = np.where(use2[..., None], j2, j1)
    else:
        raise MotionError(f'unsupported hinge layout {ks}')
    return np.clip(ang, lo, hi)


class Kinematics:
    """Joint sites, COCO-17 sites and lowest point of a humanoid at given qpos (mujoco kinematics).

    ``model``: a :class:`Humanoid` or an ``mujoco.MjModel`` of one (for example a built body file).
    """

    def __init__(self, model):
        import mujoco
        from physguide_physics.humanoid import LowestPoint
        self._mj = mujoco
        self.model = model.model() if isinstance(model, Humanoid) else model
        self.data = mujoco.MjData(self.model)
        m = self.model
        self.joint_sites = [mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_SITE, f'site_{j}') for j in JOINTS]
        self.coco_sites = coco17_site_ids(m)
        floor = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, 'floor')
        self._lowest_z = LowestPoint(m, [g for g in range(m.ngeom) if g != floor])

    def __call__(self, qpos: np.ndarray, lowest: bool = False):
        """(N, nq) -> joints (N, 24, 3), coco (N, 17, 3)[, lowest z (N,)]."""
        mj, m, d = self._mj, self.model, self.data
        n = len(qpos)
        joints, coco = np.empty((n, len(JOINTS), 3)), np.empty((n, 17, 3))
        geoms = self._lowest_z.geoms
        if lowest:          # the geoms' heights and rotations per frame, their lowest point in one go
            z, row2 = np.empty((n, len(geoms))), np.empty((n, len(geoms), 3))
        for f in range(n):
            d.qpos[:] = qpos[f]
            mj.mj_kinematics(m, d)
            joints[f] = d.site_xpos[self.joint_sites]
            coco[f] = d.site_xpos[self.coco_sites]
            if lowest:
                z[f] = d.geom_xpos[geoms, 2]
                row2[f] = d.geom_xmat[geoms, 6:9]
        return (joints, coco, self._lowest_z.of_states(z, row2)) if lowest else (joints, coco)


def body_tree(model) -> dict:
    """Kinematic tables for differentiable forward kinematics in training code.

    Returns ``parents`` (22,) parent body index (-1 for the pelvis) in tree order, ``offsets``
    (22, 3) body origins in the parent's frame (pelvis: zeros), and for the 24 joint sites and
    the 17 COCO sites ``*_body`` (index of the body carrying the site) and ``*_offset`` (3,).
    ``model``: a :class:`Humanoid` or an ``mujoco.MjModel`` of one.
    """
    import mujoco
    m = model.model() if isinstance(model, Humanoid) else model
    bodies = ['pelvis', *HINGED_BODIES]
    ids = [mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, b) for b in bodies]
    index = {bid: i for i, bid in enumerate(ids)}
    parents = np.array([-1] + [index[m.body_parentid[b]] for b in ids[1:]])
    offsets = np.array([np.zeros(3)] + [m.body_pos[b] for b in ids[1:]])

    def sites(sid):
        return np.array([index[m.site_bodyid[s]] for s in sid]), np.array([m.site_pos[s] for s in sid])
    jb, jo = sites([mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_SITE, f'site_{j}') for j in JOINTS])
    cb, co = sites(coco17_site_ids(m))
    return {'parents': parents, 'offsets': offsets, 'joint_body': jb, 'joint_offset': jo,
            'coco_body': cb, 'coco_offset': co}
