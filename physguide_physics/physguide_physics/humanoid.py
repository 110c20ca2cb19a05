"""The physguide humanoid: MJCF for MuJoCo 4.0.1 and a URDF twin, from bone offsets and body mass.

The body follows the canonical 24-joint skeleton (:mod:`physguide_physics.skeleton`): one
body per joint (``left_hip`` is the thigh, ``left_knee`` the shank, ``left_wrist`` the
hand, ...) except the hands' end points, which are sites. Each joint is one to three
hinges named ``<joint>_<axis>`` (x forward, y left, z up in the rest pose: standing,
arms at the sides, facing +x), so that a JointState is natural. Positive angles are the
named anatomical motion on both sides (the right side's axes are mirrored).

Sources:
* segment masses, centres of mass and radii of gyration: de Leva P. (1996), "Adjustments
  to Zatsiorsky-Seluyanov's segment inertia parameters", J. Biomech. 29(9):1223-1230
  (male table; the trunk's upper part gives the collars 1 % each, the head's the neck 1.5 %);
* default proportions and foot geometry: Winter D.A. (2009), "Biomechanics and Motor
  Control of Human Movement", 4th ed., segment lengths as fractions of height;
* joint ranges: American Academy of Orthopaedic Surgeons (1965), "Joint Motion: Method of
  Measuring and Recording", and Soucie J.M. et al. (2011), "Range of motion measurements:
  reference values", Haemophilia 17(3):500-507; widened by about 10 degrees so that
  motion capture of athletic motion stays inside them, and by more for the spine segments,
  collars and ankles, whose rest pose here (a straight spine, flat feet) is not the data's
  neutral curvature;
* actuator strength: peak joint torques per kilogram of body mass of the order reported
  by Anderson D.E. et al. (2007), J. Biomech. 40(14):3105-3113.
"""

from __future__ import annotations

import math
import xml.etree.ElementTree as ET
from dataclasses import dataclass, field

import numpy as np

from .skeleton import JOINTS, PARENTS, SkeletonError, twin_name


# --- hinges: (axis name, axis for the LEFT side, range min, range max in degrees) ---------------
# Axes are such that a positive angle is the named motion (left side); the right side mirrors them.
_X, _Y, _Z = (1.0, 0, 0), (0, 1.0, 0), (0, 0, 1.0)
_NX, _NY, _NZ = (-1.0, 0, 0), (0, -1.0, 0), (0, 0, -1.0)
_SPINE = (('x', _X, -35, 35), ('y', _Y, -50, 50), ('z', _Z, -40, 40))
HINGES: dict[str, tuple] = {
    'left_hip': (('x', _X, -35, 70), ('y', _NY, -35, 140), ('z', _NZ, -55, 55)),   # abd, flex, int. rot.
    'left_knee': (('y', _Y, -5, 160),),                                             # flexion
    'left_ankle': (('x', _NX, -35, 50), ('y', _Y, -45, 70), ('z', _Z, -40, 40)),     # inv, plantarflex, abd
    'left_foot': (('y', _NY, -50, 70),),                                            # toe extension
    'spine1': _SPINE, 'spine2': _SPINE, 'spine3': _SPINE,
    'neck': (('x', _X, -45, 45), ('y', _Y, -55, 70), ('z', _Z, -80, 80)),
    'head': (('x', _X, -35, 35), ('y', _Y, -35, 45), ('z', _Z, -45, 45)),
    'left_collar': (('x', _X, -30, 50), ('y', _Y, -35, 35), ('z', _NZ, -40, 40)),    # elevation, tilt, protraction
    'left_shoulder': (('x', _X, -40, 180), ('y', _NY, -70, 190), ('z', _NZ, -110, 110)),  # abd, flex, int. rot.
    'left_elbow': (('y', _NY, -10, 160),),                                          # flexion
    'left_wrist': (('x', _NX, -85, 95), ('y', _Y, -45, 45)),                        # flexion, deviation
}

# --- de Leva (1996): body -> (mass fraction, CoM fraction along the main child offset,
#     radii of gyration as fractions of segment length: transverse, sagittal, longitudinal)
SEGMENTS: dict[str, tuple[float, float, tuple[float, float, float]]] = {
    'pelvis': (0.1117, 0.389, (0.551, 0.615, 0.587)),
    'spine1': (0.08165, 0.5, (0.383, 0.482, 0.468)),
    'spine2': (0.08165, 0.5, (0.383, 0.482, 0.468)),
    'spine3': (0.1396, 0.5, (0.320, 0.505, 0.465)),
    'neck': (0.015, 0.5, (0.3, 0.3, 0.3)),
    'head': (0.0544, 0.5, (0.362, 0.376, 0.312)),
    'left_collar': (0.01, 0.5, (0.3, 0.3, 0.1)),
    'left_shoulder': (0.0271, 0.5772, (0.269, 0.285, 0.158)),
    'left_elbow': (0.0162, 0.4574, (0.265, 0.276, 0.121)),
    'left_wrist': (0.0061, 0.79, (0.513, 0.628, 0.401)),
    'left_hip': (0.1416, 0.4095, (0.329, 0.329, 0.149)),
    'left_knee': (0.0433, 0.4459, (0.249, 0.255, 0.103)),
    'left_ankle': (0.0117, 0.4415, (0.245, 0.257, 0.124)),
    'left_foot': (0.002, 0.5, (0.3, 0.3, 0.3)),
}

#: Peak torque per kg of body mass (N m / kg) by joint; actuator ctrlrange is this times the mass.
STRENGTH = {'left_hip': 2.5, 'left_knee': 2.5, 'left_ankle': 2.0, 'left_foot': 0.4,
            'spine1': 2.5, 'spine2': 2.5, 'spine3': 2.0, 'neck': 0.6, 'head': 0.3,
            'left_collar': 0.8, 'left_shoulder': 1.2, 'left_elbow': 0.8, 'left_wrist': 0.25}

# --- default rest offsets (fractions of height; x forward, y left, z up), Winter (2009) ------------
_TEMPLATE = {
    'left_hip': (0.0, 0.035, -0.053), 'left_knee': (0.0, 0.0, -0.245), 'left_ankle': (0.0, 0.0, -0.246),
    'left_foot': (0.072, 0.0, -0.027),
    'spine1': (0.0, 0.0, 0.065), 'spine2': (0.0, 0.0, 0.075), 'spine3': (0.0, 0.0, 0.030),
    'neck': (0.0, 0.0, 0.120), 'head': (0.0, 0.0, 0.050),
    'left_collar': (0.0, 0.026, 0.066), 'left_shoulder': (0.0, 0.070, 0.010),
    'left_elbow': (0.0, 0.0, -0.186), 'left_wrist': (0.0, 0.0, -0.146), 'left_hand': (0.0, 0.0, -0.065),
}
ANKLE_HEIGHT = 0.039                        # fraction of height, Winter (2009)
FOOT_ARMATURE = 0.04                        # kg m^2 per 70 kg on ankle and toe hinges (others 0.01)
HEEL_BACK = 0.04                            # heel behind the ankle, fraction of height

#: COCO-17 face sites on the head body, offsets from the head joint (fractions of height).
FACE_SITES = {'nose': (0.062, 0.0, 0.035), 'left_eye': (0.050, 0.018, 0.052),
              'right_eye': (0.050, -0.018, 0.052), 'left_ear': (-0.005, 0.043, 0.040),
              'right_ear': (-0.005, -0.043, 0.040)}

#: COCO-17 keypoints, in their order (face keypoints are head sites; see KEYPOINT_OFFSETS).
COCO17_SITES = ('nose', 'left_eye', 'right_eye', 'left_ear', 'right_ear',
                'left_shoulder', 'right_shoulder', 'left_elbow', 'right_elbow', 'left_wrist',
                'right_wrist', 'left_hip', 'right_hip', 'left_knee', 'right_knee', 'left_ankle', 'right_ankle')

#: Body keypoints that detectors do not put at the joint centre: keypoint (left side) -> (body that
#: carries the site, offset from the joint centre as fractions of height; x forward, y lateral
#: (left), z up in the rest pose). Elbows, wrists and knees sit at the joint centres.
#:
#: Where the figures come from. COCO's annotation rules do not define the body keypoints
#: anatomically, and its annotators disagree most on the hips (OKS sigma 0.107, the largest;
#: Ronchi & Perona 2017). Needham et al. (2021), "The accuracy of several pose estimation methods
#: for 3D joint centre localisation", Sci. Rep. 11:20673, triangulated OpenPose, AlphaPose and
#: DeepLabCut keypoints against marker-based joint centres: systematic differences of 30-50 mm at
#: the hip and knee, 1-15 mm at the ankle. Two open biomechanics pipelines place their detector
#: keypoints off the joint centres of their OpenSim models by hand (offsets in mm for a 1.75 m
#: body, forward / up / lateral): Pose2Sim (Pagnon et al. 2022, JOSS 7(77):4362; its COCO-17,
#: HALPE-26 and BlazePose marker sets): hip +6.8 / -15.2 / +21.9, shoulder -15.9 / -5.2 / +31.6,
#: knee +2.7 / +10.1 / +3.4, ankle 0 / +22 / +15; OpenCap (Uhlrich et al. 2023, PLoS Comput. Biol.
#: 19(10):e1011462, its OpenPose markers): hip +36 / 0 / +17.5 (noted there as found by comparing
#: triangulated keypoints with mocap markers), ankle +3 / +20 / +7.5, shoulder, elbow and knee at
#: the joint centres. Used here: the two pipelines' mean, keypoint by keypoint (a keypoint one of
#: them puts at the joint centre counts as no offset there): the hips lateral and forward of the
#: hip joints, the shoulders lateral and behind the glenohumeral joints, the ankles about 2 cm
#: above the ankle joints (on the malleoli); the elbows and knees, whose mean offsets stay under
#: 1 cm, at the joint centres. The hip keypoint rides on the pelvis, the shoulder's on the collar
#: and the ankle's on the shank, as the bony landmarks they are drawn on.
KEYPOINT_OFFSETS = {
    'left_hip': ('pelvis', (0.0122, 0.0113, -0.0043)),
    'left_shoulder': ('left_collar', (-0.0045, 0.0090, -0.0015)),
    'left_ankle': ('left_knee', (0.0009, 0.0064, 0.0121)),
}


def coco17_site_names() -> tuple[str, ...]:
    """MJCF site name of each COCO-17 keypoint, in COCO order: ``kp_<keypoint>`` for the keypoints
    of :data:`KEYPOINT_OFFSETS`, the joint's own site ``site_<joint>`` for the others."""
    return tuple(f'kp_{k}' if _left(k) in KEYPOINT_OFFSETS else f'site_{k}' for k in COCO17_SITES)


def coco17_site_ids(model) -> list[int]:
    """Site ids of the COCO-17 keypoints in an ``mujoco.MjModel``; a body file written before the
    keypoint sites existed has none, and its joint sites stand in for them."""
    import mujoco
    ids = []
    for k, name in zip(COCO17_SITES, coco17_site_names()):
        sid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SITE, name)
        if sid < 0:
            sid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SITE, f'site_{k}')
        if sid < 0:
            raise HumanoidError(f'the body model has no site for the keypoint {k}')
        ids.append(sid)
    return ids

#: (joint, parent) index pairs of the canonical skeleton, for drawing it.
PARENTS_OF_SITES = tuple((j, p) for j, p in enumerate(PARENTS) if p >= 0)

#: Bodies that can touch the floor, watched for contacts (feet at least).
CONTACT_BODIES = ('left_ankle', 'right_ankle', 'left_foot', 'right_foot', 'left_knee', 'right_knee',
                  'left_wrist', 'right_wrist', 'pelvis')


#: Canonical joints that are bodies (the hands' end points are sites on the wrist bodies).
BODIES = tuple(j for j in JOINTS if j not in ('left_hand', 'right_hand'))


class HumanoidError(ValueError):
    """Body dimensions that cannot make a humanoid."""


def geom_lowest_z(model, data, geom: int) -> float:
    """Lowest z of a box, capsule or sphere geom in the current kinematics of ``data``."""
    import mujoco
    rot = data.geom_xmat[geom].reshape(3, 3)
    size = model.geom_size[geom]
    z = float(data.geom_xpos[geom][2])
    kind = model.geom_type[geom]
    if kind == mujoco.mjtGeom.mjGEOM_BOX:
        return z - float(np.abs(rot[2]) @ size)
    if kind == mujoco.mjtGeom.mjGEOM_CAPSULE:
        return z - abs(float(rot[2, 2])) * float(size[1]) - float(size[0])
    return z - float(size[0])


class LowestPoint:
    """Lowest z over a fixed set of box, capsule and sphere geoms, in the current kinematics of a
    ``data``: :func:`geom_lowest_z` for all of them at once, their shapes read once (a call is a
    few array operations: the estimator, the tracker and the retargeter ask every frame)."""

    def __init__(self, model, geoms: np.ndarray):
        import mujoco
        self.geoms = np.asarray(geoms, dtype=int)
        kind, size = model.geom_type[self.geoms], model.geom_size[self.geoms]
        box, cap = kind == mujoco.mjtGeom.mjGEOM_BOX, kind == mujoco.mjtGeom.mjGEOM_CAPSULE
        # below its centre a geom reaches |third row of its rotation| . extent, then its radius
        self.extent = np.zeros((len(self.geoms), 3))
        self.extent[box] = size[box]
        self.extent[cap, 2] = size[cap, 1]
        self.radius = np.where(box, 0.0, size[:, 0])

    def __call__(self, data) -> float:
        return float(self.of_states(data.geom_xpos[self.geoms, 2], data.geom_xmat[self.geoms, 6:9]))

    def of_states(self, z: np.ndarray, row2: np.ndarray) -> np.ndarray:
        """The lowest z of states given their geoms' centre heights ``z`` (..., G) and the third
        rows of their rotations ``row2`` (..., G, 3): many frames in one call, the same values."""
        reach = (np.abs(row2) * self.extent).sum(axis=-1)
        return (z - reach - self.radius).min(axis=-1)


def _left(name: str) -> str:
    return name.replace('right_', 'left_')


def _mirror_vec(v) -> np.ndarray:
    v = np.asarray(v, dtype=np.float64)
    return np.array([v[0], -v[1], v[2]])


def _mirror_axis(a) -> np.ndarray:
    a = np.asarray(a, dtype=np.float64)
    return np.array([-a[0], a[1], -a[2]])


def qpos_mirror(model) -> tuple[np.ndarray, np.ndarray]:
    """(index, sign) of the reflection of a humanoid's qpos about the world's xz plane (y -> -y):
    ``q_twin = sign * q[index]`` is the mirror twin of the pose ``q``, left and right traded, on the
    same body (built mirror-symmetric). The root's position has its y negated, its quaternion
    (w, x, y, z) becomes (w, -x, y, -z) (a rotation R becomes M R M with M = diag(1, -1, 1), the
    world's and the pelvis's reflection); a hinge takes its twin's angle, with the sign that the
    two axes ask: a rotation about axis a by t reflects to one about M a by -t, so a twin whose
    axis is -M a (the right side's, :func:`_mirror_axis`) keeps the angle and one whose axis is
    M a (a y-less axis of the spine, neck or head, its own twin) negates it. ``model``: a
    ``mujoco.MjModel`` of :func:`build_humanoid` (a free root joint, hinges named
    ``<joint>_<axis>``); HumanoidError where a hinge has no twin or the axes do not mirror."""
    index, sign = np.arange(model.nq), np.ones(model.nq)
    names = [model.joint(j).name for j in range(model.njnt)]
    reflect = np.array([1.0, -1.0, 1.0])
    for j, name in enumerate(names):
        adr = int(model.jnt_qposadr[j])
        if j == 0:
            if int(model.jnt_type[j]) != 0:
                raise HumanoidError(f'joint 0 ({name}) is not the free root joint')
            sign[adr:adr + 7] = (1.0, -1.0, 1.0, 1.0, -1.0, 1.0, -1.0)
            continue
        twin = twin_name(name)
        if twin not in names:
            raise HumanoidError(f'hinge {name} has no mirror twin {twin}')
        t = names.index(twin)
        index[adr] = int(model.jnt_qposadr[t])
        axis, twin_axis = reflect * model.jnt_axis[j], model.jnt_axis[t]
        if np.allclose(twin_axis, -axis, atol=1e-9):
            sign[adr] = 1.0
        elif np.allclose(twin_axis, axis, atol=1e-9):
            sign[adr] = -1.0
        else:
            raise HumanoidError(f'the axes of {name} and {twin} do not mirror each other')
    return index, sign


def mirror_qpos(model, qpos: np.ndarray) -> np.ndarray:
    """(..., nq) qpos of a humanoid -> its mirror twin's (:func:`qpos_mirror`); its own inverse."""
    index, sign = qpos_mirror(model)
    qpos = np.asarray(qpos, dtype=np.float64)
    if qpos.shape[-1] != model.nq:
        raise HumanoidError(f'qpos must have {model.nq} values, got {qpos.shape}')
    return qpos[..., index] * sign


def hinges_of(joint: str) -> tuple:
    """(hinge name, axis, lo, hi) of a canonical joint, right side mirrored; () for the root/hands."""
    spec = HINGES.get(_left(joint), ())
    right = joint.startswith('right_')
    return tuple((f'{joint}_{ax}', _mirror_axis(v) if right else np.asarray(v, float), lo, hi)
                 for ax, v, lo, hi in spec)


def tree_order() -> list[str]:
    """Bodies in MuJoCo's order: depth first, children in :data:`JOINTS` order (the MJCF's
    document order, which is also the order of qpos, qvel and the actuators)."""
    out = []

    def visit(i):
        if JOINTS[i] in BODIES:
            out.append(JOINTS[i])
        for c in range(len(JOINTS)):
            if PARENTS[c] == i:
                visit(c)
    visit(0)
    return out


def hinge_names() -> list[str]:
    """All hinge names in qpos order (the URDF's and JointState's joint names)."""
    return [h[0] for j in tree_order()[1:] for h in hinges_of(j)]


@dataclass(frozen=True)
class BodyDims:
    """Dimensions of one body: rest offsets of the canonical joints, height and mass."""

    height: float                       #: standing height in metres
    mass: float                         #: body mass in kg
    offsets: dict = field(default_factory=dict)   #: joint -> (3,) rest offset from its parent (m)
    ankle: float | None = None          #: ankle joint height above the sole (m); None: ANKLE_HEIGHT of height

    @property
    def ankle_height(self) -> float:
        """The ankle joint's height above the flat sole (m)."""
        return float(self.ankle) if self.ankle is not None else ANKLE_HEIGHT * self.height

    @staticmethod
    def standard(height: float = 1.75, mass: float | None = None) -> 'BodyDims':
        """Average proportions (Winter 2009) scaled to ``height``; mass from BMI 22 if not given."""
        if not 0.5 <= height <= 2.6:
            raise HumanoidError(f'height {height} m is outside 0.5 to 2.6 m')
        offsets = {}
        for j in JOINTS[1:]:
            offsets[j] = _scaled(j, height)
        return BodyDims(height, float(mass if mass is not None else 22.0 * height ** 2), offsets)

    @staticmethod
    def fit(positions: np.ndarray, height: float, mass: float | None = None) -> 'BodyDims':
        """Fit to canonical joint positions (F, 24, 3) in metres: bone lengths from the data
        (median over frames, left and right averaged), directions from the template (the foot's
        descent from the frames it stands still, :func:`foot_descent`), and the
        branching offsets (pelvis to hips and spine, spine3 to neck and collars) measured in
        their parent's frame."""
        pos = np.asarray(positions, dtype=np.float64)
        if pos.ndim != 3 or pos.shape[1:] != (len(JOINTS), 3):
            raise HumanoidError(f'expected positions (F, {len(JOINTS)}, 3), got {pos.shape}')
        idx = {n: i for i, n in enumerate(JOINTS)}
        offsets = {}
        for j in JOINTS[1:]:
            p = PARENTS[idx[j]]
            length = float(np.median(np.linalg.norm(pos[:, idx[j]] - pos[:, p], axis=-1)))
            other = j.replace('left_', 'right_') if j.startswith('left_') else j.replace('right_', 'left_')
            if other != j:
                length = 0.5 * (length + float(np.median(np.linalg.norm(
                    pos[:, idx[other]] - pos[:, PARENTS[idx[other]]], axis=-1))))
            t = np.asarray(_scaled(j, height))
            offsets[j] = t / max(np.linalg.norm(t), 1e-9) * length
        # The torso takes the data's average posture as its rest pose, so that joint angles are
        # about zero on average and the biomechanical ranges apply around the subject's neutral:
        # spine segments in the pelvis frame; neck, collars and head in the upper-trunk frame,
        # turned by the average rotation between the two frames.
        def local(frame, joint, parent):
            return np.einsum('fij,fj->fi', frame, pos[:, idx[joint]] - pos[:, idx[parent]])

        def along(vec, joint, sagittal=True):
            v = np.array([vec[0], 0.0, vec[2]]) if sagittal else np.asarray(vec, float)
            return v / max(np.linalg.norm(v), 1e-9) * np.linalg.norm(offsets[joint])

        f_pelvis = _frames(pos[:, 0], pos[:, idx['left_hip']], pos[:, idx['right_hip']], pos[:, idx['spine1']])
        f_upper = _frames(pos[:, idx['spine3']], pos[:, idx['left_collar']], pos[:, idx['right_collar']],
                          pos[:, idx['neck']])
        hips = {k: np.median(local(f_pelvis, k, 'pelvis'), axis=0) for k in ('left_hip', 'right_hip', 'spine1')}
        left = 0.5 * (hips['left_hip'] + _mirror_vec(hips['right_hip']))
        offsets['left_hip'], offsets['right_hip'] = left, _mirror_vec(left)
        offsets['spine1'] = along(hips['spine1'], 'spine1')
        for j, parent in (('spine2', 'spine1'), ('spine3', 'spine2')):
            offsets[j] = along(np.median(local(f_pelvis, j, parent), axis=0), j)
        turn = _mean_rotation(np.einsum('fij,fkj->fik', f_pelvis, f_upper))     # upper frame -> pelvis frame
        upper = {k: turn @ np.median(local(f_upper, k, p), axis=0)
                 for k, p in (('left_collar', 'spine3'), ('right_collar', 'spine3'), ('neck', 'spine3'),
                              ('head', 'neck'))}
        left = 0.5 * (upper['left_collar'] + _mirror_vec(upper['right_collar']))
        offsets['left_collar'], offsets['right_collar'] = left, _mirror_vec(left)
        offsets['neck'] = along(upper['neck'], 'neck')
        offsets['head'] = along(upper['head'], 'head')
        # The foot: its sole is flat in the rest pose, so the ankle-to-toe offset has to descend as the
        # data's does while the foot is flat on the floor (see foot_descent); the average ankle angle
        # (the foot in the shank frame) would tilt every standing sole toes-down by some 10 to 30 degrees.
        # A skeleton whose ankle joint sits higher above its toe joint than the template's foot allows
        # gets a taller foot (ankle above the sole), not a tilted one.
        descent = foot_descent(pos)
        length = 0.5 * (np.linalg.norm(offsets['left_foot']) + np.linalg.norm(offsets['right_foot']))
        foot = length * np.array([math.cos(descent), 0.0, -math.sin(descent)])
        offsets['left_foot'], offsets['right_foot'] = foot, _mirror_vec(foot)
        ankle = max(ANKLE_HEIGHT * height, -foot[2] + MIN_TOE_HEIGHT * height)
        if any(np.linalg.norm(offsets[j]) < 1e-3 for j in JOINTS[1:]):
            short = [j for j in JOINTS[1:] if np.linalg.norm(offsets[j]) < 1e-3]
            raise HumanoidError(f'bones of zero length: {", ".join(short)}')
        return BodyDims(float(height), float(mass if mass is not None else 22.0 * height ** 2), offsets,
                        ankle=None if ankle <= ANKLE_HEIGHT * height + 1e-12 else float(ankle))

    def offset(self, joint: str) -> np.ndarray:
        return np.asarray(self.offsets[joint], dtype=np.float64)

    def rest_positions(self) -> np.ndarray:
        """(24, 3) joint positions in the rest pose, feet on the floor (z = 0 under the soles)."""
        pos = np.zeros((len(JOINTS), 3))
        for i, j in enumerate(JOINTS[1:], 1):
            pos[i] = pos[PARENTS[i]] + self.offset(j)
        ankle_z = 0.5 * (pos[JOINTS.index('left_ankle'), 2] + pos[JOINTS.index('right_ankle'), 2])
        pos[:, 2] += self.ankle_height - ankle_z
        return pos


#: the toe joint at least this high above the sole (fraction of height; the toe box's height)
MIN_TOE_HEIGHT = 0.008
#: a foot is still (flat on the floor, or standing) when its ankle and toe joints move less than
#: this per frame (m; 15 cm/s at 30 fps)
STILL_STEP = 0.005


def foot_descent(positions: np.ndarray, min_frames: int = 10) -> float:
    """Angle (rad) by which the ankle-to-toe line descends below the horizontal while a foot is
    flat on the floor, from canonical joint positions (F, 24, 3), z up: the median over the frames
    in which the ankle and toe joints of a foot are both still (:data:`STILL_STEP`), both feet
    together. A foot at heel strike or push-off moves; a standing or mid-stance foot is flat. The
    template's angle (Winter 2009) with fewer than ``min_frames`` such frames."""
    pos = np.asarray(positions, dtype=np.float64)
    angles = []
    for side in ('left', 'right'):
        a, t = pos[:, JOINTS.index(f'{side}_ankle')], pos[:, JOINTS.index(f'{side}_foot')]
        step_a = np.r_[np.inf, np.linalg.norm(np.diff(a, axis=0), axis=-1)]
        step_t = np.r_[np.inf, np.linalg.norm(np.diff(t, axis=0), axis=-1)]
        still = (step_a < STILL_STEP) & (step_t < STILL_STEP)
        d = a[still] - t[still]
        angles.append(np.arctan2(d[:, 2], np.linalg.norm(d[:, :2], axis=-1)))
    angles = np.concatenate(angles)
    angles = angles[np.isfinite(angles)]
    if len(angles) < min_frames:
        x, _, z = _TEMPLATE['left_foot']
        return float(math.atan2(-z, x))
    return float(np.clip(np.median(angles), 0.0, math.radians(45.0)))


def _scaled(joint: str, height: float) -> tuple:
    v = np.asarray(_TEMPLATE[_left(joint)]) * height
    return tuple(_mirror_vec(v) if joint.startswith('right_') else v)


def _frames(origin, lat_l, lat_r, up_child) -> np.ndarray:
    """(F, 3, 3) rows x (forward), y (left), z (up) of a body frame from landmarks."""
    y = lat_l - lat_r
    y /= np.linalg.norm(y, axis=-1, keepdims=True)
    up = up_child - origin
    x = np.cross(y, up)
    x /= np.linalg.norm(x, axis=-1, keepdims=True)
    z = np.cross(x, y)
    return np.stack([x, y, z], axis=1)


def _mean_rotation(rots: np.ndarray) -> np.ndarray:
    """The rotation nearest to the mean of (F, 3, 3) rotations (projection by SVD)."""
    u, _, vt = np.linalg.svd(np.mean(rots, axis=0))
    r = u @ vt
    if np.linalg.det(r) < 0:
        u[:, -1] *= -1
        r = u @ vt
    return r


def _main_child(joint: str) -> str | None:
    kids = [JOINTS[i] for i, p in enumerate(PARENTS) if p >= 0 and JOINTS[p] == joint]
    if not kids:
        return None
    for pref in ('spine1', 'neck', 'head'):
        if pref in kids:
            return pref
    return kids[0]


def _segment_vector(dims: BodyDims, joint: str) -> np.ndarray:
    """Vector from a body's origin to the end of its segment (main child, or a fixed extent)."""
    h = dims.height
    if joint == 'head':
        return np.array([0.0, 0.0, 0.13 * h])
    if _left(joint) == 'left_wrist':
        return dims.offset(joint.replace('wrist', 'hand'))
    if _left(joint) == 'left_foot':
        return np.array([0.045 * h, 0.0, 0.0])
    if _left(joint) == 'left_ankle':
        v = dims.offset(joint.replace('ankle', 'foot'))
        return np.array([v[0] + HEEL_BACK * h, 0.0, 0.0])
    child = _main_child(joint)
    return dims.offset(child)


def _inertial(dims: BodyDims, joint: str) -> tuple[float, np.ndarray, np.ndarray]:
    """(mass, CoM position in the body frame, 3x3 inertia about the CoM) of a body."""
    frac, com_frac, radii = SEGMENTS[_left(joint)]
    mass = frac * dims.mass
    seg = _segment_vector(dims, joint)
    length = max(float(np.linalg.norm(seg)), 0.02 * dims.height)
    if _left(joint) == 'left_ankle':
        com = np.array([-HEEL_BACK * dims.height + com_frac * length, 0.0,
                        -0.5 * dims.ankle_height])
    elif joint == 'head':
        com = np.array([0.015 * dims.height, 0.0, 0.05 * dims.height])
    else:
        com = com_frac * seg
    axis = seg / max(np.linalg.norm(seg), 1e-9)
    # principal frame: longitudinal along the segment
    helper = np.array([0.0, 1.0, 0.0]) if abs(axis[1]) < 0.9 else np.array([1.0, 0.0, 0.0])
    e1 = np.cross(helper, axis)
    e1 /= np.linalg.norm(e1)
    e2 = np.cross(axis, e1)
    r_t, r_s, r_l = (np.asarray(radii) * length) ** 2 * mass
    rot = np.stack([e1, e2, axis], axis=1)
    inertia = rot @ np.diag([r_t, r_s, r_l]) @ rot.T
    return mass, com, inertia


def _fmt(v) -> str:
    return ' '.join(f'{float(x):.6g}' for x in np.ravel(v))


@dataclass(frozen=True)
class Humanoid:
    """A generated humanoid: its MJCF and URDF text, names, and control gains."""

    dims: BodyDims
    mjcf: str
    urdf: str
    hinges: tuple[str, ...]            #: hinge names, in qpos (and actuator) order after the 7 root coordinates
    ctrl_limit: np.ndarray             #: (n_hinges,) peak torque per hinge (N m), the servos' forcerange
    kp: np.ndarray                     #: (n_hinges,) servo stiffness (N m / rad)
    kd: np.ndarray                     #: (n_hinges,) servo damping (N m s / rad)
    standing_height: float             #: root (pelvis) height in the rest pose, feet on the floor

    def qpos_names(self) -> list[str]:
        return ['root_x', 'root_y', 'root_z', 'root_qw', 'root_qx', 'root_qy', 'root_qz', *self.hinges]

    def rest_qpos(self) -> np.ndarray:
        q = np.zeros(7 + len(self.hinges))
        q[2] = self.standing_height
        q[3] = 1.0
        return q

    def model(self):
        """A fresh mujoco.MjModel (imports mujoco)."""
        import mujoco
        return mujoco.MjModel.from_xml_string(self.mjcf)


def build_humanoid(dims: BodyDims, name: str = 'physguide_humanoid', floor: bool = True,
                   timestep: float = 0.005) -> Humanoid:
    """Generate the MJCF and URDF of a humanoid with ``dims``."""
    if dims.mass <= 0 or dims.height <= 0:
        raise HumanoidError(f'mass and height must be positive (got {dims.mass} kg, {dims.height} m)')
    missing = [j for j in JOINTS[1:] if j not in dims.offsets]
    if missing:
        raise SkeletonError(f'offsets missing for {", ".join(missing)}')
    h, m_body = dims.height, dims.mass
    rest = dims.rest_positions()
    root_z = float(rest[0, 2])

    mj = ET.Element('mujoco', model=name)
    ET.SubElement(mj, 'compiler', angle='degree', autolimits='true')   # ranges in degrees; qpos in radians
    ET.SubElement(mj, 'option', timestep=f'{timestep:g}', integrator='implicitfast')
    default = ET.SubElement(mj, 'default')
    ET.SubElement(default, 'joint', type='hinge', armature=f'{0.01 * m_body / 70:.4g}',
                  damping=f'{0.5 * m_body / 70:.4g}', limited='true')
    ET.SubElement(default, 'geom', contype='1', conaffinity='0', condim='3', friction='1.0 0.02 0.002',
                  solref='0.01 1', solimp='0.95 0.99 0.001', rgba='0.75 0.62 0.52 1')
    ET.SubElement(default, 'site', size=f'{0.008 * h:.4g}', rgba='0.2 0.4 0.9 1', group='3')
    asset = ET.SubElement(mj, 'asset')
    ET.SubElement(asset, 'texture', name='grid', type='2d', builtin='checker', width='256', height='256',
                  rgb1='0.35 0.4 0.45', rgb2='0.45 0.5 0.55')
    ET.SubElement(asset, 'material', name='grid', texture='grid', texrepeat='8 8', reflectance='0.1')
    world = ET.SubElement(mj, 'worldbody')
    ET.SubElement(world, 'light', pos='0 0 4', dir='0 0 -1', directional='true')
    if floor:
        ET.SubElement(world, 'geom', name='floor', type='plane', size='20 20 0.1', material='grid',
                      contype='0', conaffinity='1', condim='3', friction='1.0 0.02 0.002')
    bodies = {}
    ctrl, kp, kd, hinges = [], [], [], []
    for i, j in enumerate(JOINTS):
        if j not in BODIES:
            continue
        parent_el = world if i == 0 else bodies[JOINTS[PARENTS[i]]]
        pos = np.array([0.0, 0.0, root_z]) if i == 0 else dims.offset(j)
        body = ET.SubElement(parent_el, 'body', name=j, pos=_fmt(pos))
        bodies[j] = body
        mass, com, inertia = _inertial(dims, j)
        ET.SubElement(body, 'inertial', pos=_fmt(com), mass=f'{mass:.6g}',
                      fullinertia=_fmt([inertia[0, 0], inertia[1, 1], inertia[2, 2],
                                        inertia[0, 1], inertia[0, 2], inertia[1, 2]]))
        if i == 0:
            ET.SubElement(body, 'freejoint', name='root')
        for hname, axis, lo, hi in hinges_of(j):
            attrs = {}
            if _left(j) in ('left_ankle', 'left_foot'):
                # the light feet carry the body: more reflected inertia on their hinges keeps the
                # stiff ankle servos from flicking a foot into the floor at heel strike
                attrs['armature'] = f'{FOOT_ARMATURE * m_body / 70:.4g}'
            ET.SubElement(body, 'joint', name=hname, axis=_fmt(axis), range=f'{lo:g} {hi:g}', **attrs)
            strength = STRENGTH[_left(j)] * m_body
            hinges.append(hname)
            ctrl.append(strength)
            kp.append(strength / 0.5)                 # saturates at half a radian of error
            kd.append(0.05 * strength / 0.5)          # 50 ms time constant
        _add_geoms(body, dims, j)
        ET.SubElement(body, 'site', name=f'site_{j}', pos='0 0 0')
        if _left(j) == 'left_wrist':
            hand = j.replace('wrist', 'hand')
            ET.SubElement(body, 'site', name=f'site_{hand}', pos=_fmt(dims.offset(hand)))
        for keypoint, pos in _keypoint_sites(dims, rest, j):
            ET.SubElement(body, 'site', name=f'kp_{keypoint}', pos=_fmt(pos), rgba='0.9 0.2 0.2 1')
        if j == 'head':
            for face, off in FACE_SITES.items():
                ET.SubElement(body, 'site', name=f'site_{face}', pos=_fmt(np.asarray(off) * h),
                              rgba='0.9 0.2 0.2 1')
    # Position servos (ctrl = target angle, radians): the damping term is integrated implicitly
    # by implicitfast, which keeps stiff PD stable at 200 Hz; force limited to the joint's strength.
    # A feed-forward torque (inverse dynamics) goes to qfrc_applied.
    order = hinge_names()                          # qpos order; bodies were added in JOINTS order
    perm = [hinges.index(h) for h in order]
    hinges = order
    ctrl, kp, kd = ([vals[i] for i in perm] for vals in (ctrl, kp, kd))
    act = ET.SubElement(mj, 'actuator')
    for hname, limit, p_gain, d_gain in zip(hinges, ctrl, kp, kd):
        ET.SubElement(act, 'position', name=hname, joint=hname, kp=f'{p_gain:.5g}', kv=f'{d_gain:.5g}',
                      forcerange=f'{-limit:.5g} {limit:.5g}', inheritrange='1')
    ET.indent(mj)
    mjcf = ET.tostring(mj, encoding='unicode')
    urdf = _urdf(dims, name, hinges)
    return Humanoid(dims, mjcf, urdf, tuple(hinges), np.array(ctrl), np.array(kp), np.array(kd), root_z)


def _keypoint_sites(dims: BodyDims, rest: np.ndarray, body: str) -> list[tuple[str, np.ndarray]]:
    """(keypoint, position in ``body``'s frame) of the :data:`KEYPOINT_OFFSETS` sites it carries;
    ``rest``: :meth:`BodyDims.rest_positions` (body frames are parallel in the rest pose)."""
    out = []
    for kp_left, (carrier_left, off) in KEYPOINT_OFFSETS.items():
        for side in ('left_', 'right_'):
            kp, carrier = kp_left.replace('left_', side), carrier_left.replace('left_', side)
            if carrier != body:
                continue
            centre = rest[JOINTS.index(kp)] - rest[JOINTS.index(carrier)]
            o = np.asarray(off, dtype=np.float64) * dims.height
            out.append((kp, centre + (o if side == 'left_' else _mirror_vec(o))))
    return out


def _add_geoms(body, dims: BodyDims, joint: str) -> None:
    h = dims.height
    lj = _left(joint)
    radius = {'left_hip': 0.034, 'left_knee': 0.026, 'left_shoulder': 0.022, 'left_elbow': 0.018,
              'spine1': 0.06, 'spine2': 0.062, 'spine3': 0.06, 'neck': 0.025, 'left_collar': 0.02,
              'pelvis': 0.06}.get(lj)
    if lj == 'left_ankle':
        toe = dims.offset(joint.replace('ankle', 'foot'))
        ah = dims.ankle_height
        x0, x1 = -HEEL_BACK * h, toe[0]
        half = np.array([(x1 - x0) / 2, 0.025 * h, ah / 2])
        ET.SubElement(body, 'geom', name=f'{joint}_geom', type='box', size=_fmt(half),
                      pos=_fmt([(x0 + x1) / 2, 0.0, -ah / 2]))
    elif lj == 'left_foot':
        th = (dims.ankle_height + dims.offset(joint)[2])     # toe joint height above the sole
        half = np.array([0.0225 * h, 0.025 * h, max(th, 0.004 * h) / 2])
        ET.SubElement(body, 'geom', name=f'{joint}_geom', type='box', size=_fmt(half),
                      pos=_fmt([half[0], 0.0, -th + half[2]]))
    elif lj == 'left_wrist':
        hand = dims.offset(joint.replace('wrist', 'hand'))
        ET.SubElement(body, 'geom', name=f'{joint}_geom', type='capsule', size=f'{0.013 * h:.4g}',
                      fromto=_fmt(np.concatenate([0.2 * hand, 0.8 * hand])))
    elif joint == 'head':
        ET.SubElement(body, 'geom', name='head_geom', type='sphere', size=f'{0.055 * h:.4g}',
                      pos=_fmt([0.01 * h, 0.0, 0.045 * h]))
    elif joint == 'pelvis':
        hip = dims.offset('left_hip')
        ET.SubElement(body, 'geom', name='pelvis_geom', type='capsule', size=f'{radius * h:.4g}',
                      fromto=_fmt([0.0, hip[1], 0.3 * hip[2], 0.0, -hip[1], 0.3 * hip[2]]))
    else:
        seg = _segment_vector(dims, joint)
        if lj in ('spine1', 'spine2', 'spine3'):
            width = 0.06 * h
            ET.SubElement(body, 'geom', name=f'{joint}_geom', type='capsule', size=f'{radius * h * 0.9:.4g}',
                          fromto=_fmt([0.0, width, 0.5 * seg[2], 0.0, -width, 0.5 * seg[2]]))
        else:
            ET.SubElement(body, 'geom', name=f'{joint}_geom', type='capsule', size=f'{radius * h:.4g}',
                          fromto=_fmt(np.concatenate([0.1 * seg, 0.9 * seg])))


def _urdf(dims: BodyDims, name: str, hinges: list[str]) -> str:
    """URDF twin: same link (body) names, hinge names and axes; multi-hinge joints chain through
    massless links ``<hinge>_link`` in the MJCF order (so rotations compose the same way)."""
    robot = ET.Element('robot', name=name)
    mat = ET.SubElement(robot, 'material', name='skin')
    ET.SubElement(mat, 'color', rgba='0.75 0.62 0.52 1')

    def link(lname, inertial=None, visual=None):
        el = ET.SubElement(robot, 'link', name=lname)
        if inertial is not None:
            mass, com, inertia = inertial
            ine = ET.SubElement(el, 'inertial')
            ET.SubElement(ine, 'origin', xyz=_fmt(com), rpy='0 0 0')
            ET.SubElement(ine, 'mass', value=f'{mass:.6g}')
            ET.SubElement(ine, 'inertia', ixx=f'{inertia[0, 0]:.6g}', iyy=f'{inertia[1, 1]:.6g}',
                          izz=f'{inertia[2, 2]:.6g}', ixy=f'{inertia[0, 1]:.6g}',
                          ixz=f'{inertia[0, 2]:.6g}', iyz=f'{inertia[1, 2]:.6g}')
        if visual is not None:
            vis = ET.SubElement(el, 'visual')
            origin, geom = visual
            ET.SubElement(vis, 'origin', xyz=_fmt(origin[0]), rpy=_fmt(origin[1]))
            g = ET.SubElement(vis, 'geometry')
            ET.SubElement(g, geom[0], **geom[1])
            ET.SubElement(vis, 'material', name='skin')
        return el

    def joint(jname, jtype, parent, child, xyz, axis=None, limits=None):
        el = ET.SubElement(robot, 'joint', name=jname, type=jtype)
        ET.SubElement(el, 'parent', link=parent)
        ET.SubElement(el, 'child', link=child)
        ET.SubElement(el, 'origin', xyz=_fmt(xyz), rpy='0 0 0')
        if axis is not None:
            ET.SubElement(el, 'axis', xyz=_fmt(axis))
        if limits is not None:
            ET.SubElement(el, 'limit', lower=f'{np.deg2rad(limits[0]):.6g}', upper=f'{np.deg2rad(limits[1]):.6g}',
                          effort=f'{limits[2]:.5g}', velocity='20')

    for i, j in enumerate(JOINTS):
        if j not in BODIES:
            continue
        seg = _segment_vector(dims, j)
        length = float(np.linalg.norm(seg))
        # a cylinder along the segment for a viewer
        axis = seg / max(length, 1e-9)
        rpy = _rpy_z_to(axis)
        visual = ((0.5 * seg, rpy), ('cylinder', {'radius': f'{0.02 * dims.height:.4g}', 'length': f'{length:.4g}'}))
        link(j, _inertial(dims, j), visual)
        if i == 0:
            continue
        parent = JOINTS[PARENTS[i]]
        chain = hinges_of(j)
        prev, xyz = parent, dims.offset(j)
        for k, (hname, ax, lo, hi) in enumerate(chain):
            child = j if k == len(chain) - 1 else f'{hname}_link'
            if child != j:
                link(child)
            effort = STRENGTH[_left(j)] * dims.mass
            joint(hname, 'revolute', prev, child, xyz, ax, (lo, hi, effort))
            prev, xyz = child, np.zeros(3)
        if not chain:
            joint(f'{j}_fixed', 'fixed', parent, j, dims.offset(j))
    for hand in ('left_hand', 'right_hand'):
        link(hand)
        joint(f'{hand}_fixed', 'fixed', hand.replace('hand', 'wrist'), hand, dims.offset(hand))
    ET.indent(robot)
    assert set(hinges) <= {j.get('name') for j in robot.iter('joint')}
    return '<?xml version="1.0"?>\n' + ET.tostring(robot, encoding='unicode')


def _rpy_z_to(axis: np.ndarray) -> np.ndarray:
    """Roll-pitch-yaw turning +z onto ``axis`` (for URDF cylinder visuals)."""
    x, y, z = axis
    pitch = np.arctan2(np.hypot(x, y), z)
    yaw = np.arctan2(y, x)
    return np.array([0.0, pitch, yaw])
