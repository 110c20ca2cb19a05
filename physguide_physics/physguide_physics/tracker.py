"""Physics tracker: the simulated humanoid follows a reference motion (ROS-free).

Controller (model-based, per frame of the reference at ``fps``, simulated with ``substeps``
MuJoCo steps per frame, 480 Hz by default, real gravity and floor contact):

* position servos on every hinge toward the reference angles, interpolated over the substeps;
* inverse-dynamics feed-forward: ``mj_inverse`` on the reference (contacts off) gives the
  generalized forces that realise it; the root part of them (the wrench the environment must
  supply) is distributed, by least squares, to the feet that are on the floor in the
  simulation, and the hinge torques are corrected by those contact forces through the feet's
  Jacobians; the servos' damping on the reference velocity is added back;
* optionally (``foot_hz``) swing-foot placement: hinge torques J^T F of each leg whose foot
  is off the floor, F a PD toward the reference's ankle position;
* the ankle strategy (``stance_foot``; 0 turns it off): each foot on the floor has its ankle servos'
  targets turned by the rotation (pitch and roll) that takes the simulated foot to the
  reference foot's orientation in the world, so the sole stands as the reference's does even
  while the body leans away from the reference, and the ankle pushes the body back; only while
  the reference foot is on the floor with a near-level sole (``stance_foot_tilt``,
  ``stance_foot_height``: turned toward a running reference's heel strike or push-off, the foot
  lifted the body off the floor);
* a residual root force and torque (residual force control): a PD on the root's position and
  orientation error plus whatever part of the root wrench the feet cannot carry, clipped to
  ``residual_force`` times body weight and ``residual_torque`` times body weight times height.
  With ``residual_force`` < 1 the character cannot hold itself in the air.

Success: a frame fails when the mean distance between simulated and reference joint sites
exceeds ``fail_error`` (m) or the pelvis drops below ``fall_height`` times its reference
height; the character is then re-seeded from the reference, its lowest point on the floor (the frame is masked and the
reset counted). A step with NaN or MuJoCo's bad-acceleration warning is reset the same way
(reason ``unstable``); a reference frame with NaN or absurd speed is not tracked: the last
valid reference is held and the frame is reported ``invalid_reference``. No NaN leaves here.

Streaming: :meth:`Tracker.simulate` re-simulates the uncommitted window from the committed
state (exact MuJoCo state, so the same inputs give the same outputs) as often as asked,
and ``commit=k`` moves the committed state past the first k frames. The model is built once.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import math

import numpy as np

from .humanoid import CONTACT_BODIES, Humanoid, LowestPoint
from .skeleton import JOINTS

G = 9.81


#: while the simulated character's lowest point is this close to the floor (m), the glide after a
#: re-seed keeps its lowest point at the character's
GLIDE_STANDS = 0.01


#: the ankle strategy's settings and their ranges (the physics_tracker parameters and ``physguide eval``'s options)
STANCE_FOOT_RANGES = {'stance_foot': (0.0, 2.0), 'stance_foot_tilt': (0.0, 3.2), 'stance_foot_height': (0.0, 1.0)}


@dataclass(frozen=True)
class TrackerConfig:
    """Settings of the tracker (defaults are what the benchmark measures)."""

    fps: float = 30.0                 #: reference frame rate
    substeps: int = 16                #: MuJoCo steps per frame (16 at 30 fps: 480 Hz)
    residual_force: float = 0.3       #: residual root force bound, times body weight (< 1: no floating)
    residual_torque: float = 0.1      #: residual root torque bound, times body weight times height
    root_kp: float = 400.0            #: residual PD on root position (1/s^2, times mass)
    root_kd: float = 40.0             #: (1/s, times mass)
    rot_kp: float = 200.0             #: residual PD on root orientation (1/s^2, times m H^2 / 12)
    rot_kd: float = 30.0
    feedforward: bool = True          #: inverse-dynamics feed-forward
    servo_hz: float = 4.0             #: servo bandwidth: kp = (2 pi f)^2 M_ii, kv = 2 zeta (2 pi f) M_ii
    servo_damping: float = 0.5        #: zeta of the servos
    servo_saturation: float = 0.2     #: stiffness floor: a servo reaches its strength at this error (rad)
    fail_error: float = 0.25          #: a frame fails above this mean joint distance (m)
    fall_height: float = 0.5          #: ... or when the pelvis is below this share of its reference height
    max_hinge_speed: float = 40.0     #: reference hinge speed above this (rad/s) is invalid
    max_root_speed: float = 15.0      #: reference root speed above this (m/s) is invalid
    foot_hz: float = 0.0              #: swing-foot placement: a foot off the floor in the simulation is pulled
                                      #: toward the reference's foot (world position of its ankle) by hinge
                                      #: torques of its leg, J^T F with F a PD of this bandwidth on the
                                      #: leg's mass; 0: off. For clean references (motion capture) 6 lands
                                      #: the feet where they step; estimated references are better off
                                      #: without it (their feet are less sure than their posture)
    stance_foot: float = 1.0          #: ankle strategy: share (0..2) of the world pitch and roll between the
                                      #: simulated and the reference foot added to the ankle servos' targets of
                                      #: each foot on the floor (1, the default: the sole turned all the way to
                                      #: the reference's; 0: off, the ankles track their angles only). It lowers
                                      #: the stance ankle error on validation (41.6 -> 37.2 mm on 2D keypoints);
                                      #: without the guards below it doubled it on running (validation clip
                                      #: CMU 78_07)
    stance_foot_tilt: float = 0.45    #: the ankle strategy leaves a foot alone while the reference's sole is
                                      #: tilted more than this (rad) from level (a heel strike, a push-off)
    stance_foot_height: float = 0.03  #: ... or while the reference foot's lowest point is higher than this
                                      #: (m) above the floor (the reference lifts it)
    reseed_on_floor: bool = True      #: (re-)seed with the lowest point on the floor, not only out of it: a
                                      #: reference floating above the floor would drop the character and fail again
    reseed_blend: int = 15            #: after a re-seed the published output (TrackResult.output) glides from
                                      #: where the failed character was to the re-seeded one (never below the
                                      #: floor: lifted where the blend would put a point under it; and with its
                                      #: lowest point at the character's while that stands, GLIDE_STANDS) over up to this
                                      #: many frames, removing at most half
                                      #: the reference's motion per frame (at least 1 cm; 0: jump at once);
                                      #: a root more than 1 m away (the reference teleported) jumps at once


@dataclass
class ContactInfo:
    """Contact of one monitored body with the floor in one frame."""

    body: str
    in_contact: bool
    normal_force: float
    point: np.ndarray
    normal: np.ndarray


@dataclass
class TrackResult:
    """What the simulated character did over a window of N frames."""

    qpos: np.ndarray                 #: (N, nq) simulated generalized coordinates
    joints: np.ndarray               #: (N, 24, 3) simulated joint sites (world, m)
    success: np.ndarray              #: (N,) bool
    error: np.ndarray                #: (N,) mean joint distance to the reference (m); for a failed frame the
                                     #: distance that failed it (before the re-seed); -1 when unstable
    reasons: list                    #: (N,) 'ok', 'tracking_error', 'fall', 'unstable', 'invalid_reference'
    contacts: list                   #: (N,) lists of ContactInfo, one per monitored body ([] with
                                     #: simulate(contacts=False))
    resets: int                      #: resets in this window
    residual: np.ndarray = field(default_factory=lambda: np.zeros((0, 6)))  #: (N, 6) mean residual wrench
    output: np.ndarray | None = None  #: (N, nq) what to publish: ``qpos``, except after a re-seed, where it
                                      #: glides from the failed character to the re-seeded one (reseed_blend)
    fallback: bool = False           #: the frames are the fallback reference's (see :meth:`Tracker.simulate`)
    committed: bool = True           #: False: a ``tentative`` commit that failed, so nothing was committed


def _qmul(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Hamilton product of quaternions w x y z."""
    aw, ax, ay, az = a
    bw, bx, by, bz = b
    return np.array([aw * bw - ax * bx - ay * by - az * bz, aw * bx + ax * bw + ay * bz - az * by,
                     aw * by - ax * bz + ay * bw + az * bx, aw * bz + ax * by - ay * bx + az * bw])


def _qconj(q: np.ndarray) -> np.ndarray:
    return np.array([q[0], -q[1], -q[2], -q[3]])


def _qpow(q: np.ndarray, w: float) -> np.ndarray:
    """The rotation ``q`` scaled to the fraction ``w`` of its angle (slerp from identity)."""
    q = q if q[0] >= 0 else -q
    angle = 2.0 * np.arccos(np.clip(q[0], -1.0, 1.0))
    s = np.sin(angle / 2)
    if s < 1e-9:
        return np.array([1.0, 0.0, 0.0, 0.0])
    axis = q[1:] / s
    return np.concatenate([[np.cos(w * angle / 2)], np.sin(w * angle / 2) * axis])


def _friction_cone(forces: np.ndarray, mu: float) -> np.ndarray:
    """(P, 3) world forces projected to have a non-negative normal (z) and |tangential| <= mu z."""
    out = forces.copy()
    out[:, 2] = np.maximum(out[:, 2], 0.0)
    tang = np.linalg.norm(out[:, :2], axis=1)
    cap = mu * out[:, 2]
    scale = np.where(tang > cap, cap / np.maximum(tang, 1e-12), 1.0)
    out[:, :2] *= scale[:, None]
    return out


class Tracker:
    """MuJoCo tracking of reference motions for one humanoid."""

    def __init__(self, humanoid: Humanoid, config: TrackerConfig = TrackerConfig()):
        import mujoco
        self._mj = mujoco
        self.humanoid = humanoid
        self.config = config
        m = humanoid.model()
        m.opt.timestep = 1.0 / (config.fps * config.substeps)
        self.model = m
        self.data = mujoco.MjData(m)
        self.ref_model = humanoid.model()
        self.ref_model.opt.disableflags |= mujoco.mjtDisableBit.mjDSBL_CONTACT
        self.ref_data = mujoco.MjData(self.ref_model)
        self.nq, self.nv = m.nq, m.nv
        self.mass = float(m.body_subtreemass[1])
        self.height = float(humanoid.dims.height)
        self.site_ids = [mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_SITE, f'site_{j}') for j in JOINTS]
        self.contact_bodies = [mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, b) for b in CONTACT_BODIES]
        self.foot_bodies = [mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, b)
                            for b in ('left_ankle', 'right_ankle', 'left_foot', 'right_foot')]
        self.floor = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, 'floor')
        self._body_geoms = np.array([g for g in range(m.ngeom) if g != self.floor])
        self._lowest = LowestPoint(m, self._body_geoms)      # the reference model's geoms are the same
        self.friction = float(m.geom_friction[self.floor][0])
        self.torque_limit = np.asarray(humanoid.ctrl_limit)
        self.kv = self._tune_servos()
        self.ctrl_lo = m.actuator_ctrlrange[:, 0].copy()
        self.ctrl_hi = m.actuator_ctrlrange[:, 1].copy()
        self._spec = mujoco.mjtState.mjSTATE_INTEGRATION
        self._committed = None
        self._glide_committed, self._glide_i_committed, self._last_out, self._last_ref = None, 0, None, None
        self._jacp = np.zeros((3, self.nv))
        # residual PD constants (see _residual)
        inertia = self.mass * self.height ** 2 / 12.0
        self._kp_lin, self._kd_lin = self.mass * config.root_kp, self.mass * config.root_kd
        self._kp_rot, self._kd_rot = inertia * config.rot_kp, inertia * config.rot_kd
        self._fmax = config.residual_force * self.mass * G
        self._tmax = config.residual_torque * self.mass * G * self.height
        self._err = np.zeros(3)
        # swing-foot placement: per side the ankle site, the foot bodies and the leg's mass
        self._feet = []
        for k, side in enumerate(('left', 'right')):
            hip = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, f'{side}_hip')
            self._feet.append({'site': self.site_ids[JOINTS.index(f'{side}_ankle')],
                               'bodies': set(self.foot_bodies[k::2]),       # its ankle and foot bodies
                               'mass': float(m.body_subtreemass[hip])})
        self._jac_site = np.zeros((3, self.nv))
        # ankle strategy: per side the ankle body, its pitch and roll hinges (joint ids, actuator indices)
        act_of = {int(j): a for a, j in enumerate(m.actuator_trnid[:, 0])}
        for k, side in enumerate(('left', 'right')):
            joints = [mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, f'{side}_ankle_{ax}') for ax in 'xy']
            self._feet[k].update(body=mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, f'{side}_ankle'),
                                 joints=joints, actuators=[act_of[j] for j in joints])
            ref_bodies = {mujoco.mj_name2id(self.ref_model, mujoco.mjtObj.mjOBJ_BODY, f'{side}_{b}')
                          for b in ('ankle', 'foot')}
            self._feet[k]['ref_lowest'] = LowestPoint(self.ref_model, [g for g in range(self.ref_model.ngeom)
                                                                       if self.ref_model.geom_bodyid[g] in ref_bodies])
        # the guard on the reference sole's tilt, arccos of its z axis' up component, compared as that cosine
        self._min_up = np.cos(config.stance_foot_tilt) if config.stance_foot_tilt < np.pi else -np.inf
        self._quat = np.zeros(4)
        self._rotvec = np.zeros(3)

    def _tune_servos(self) -> np.ndarray:
        """Servo gains from the joint-space inertia at the rest pose (critically damped at
        ``servo_hz``), so light and heavy segments track alike; returns kv per hinge."""
        mj, m = self._mj, self.model
        d = mj.MjData(m)
        d.qpos[:] = self.humanoid.rest_qpos()
        mj.mj_forward(m, d)
        full = np.zeros((m.nv, m.nv))
        mj.mj_fullM(m, d, full)
        dof = m.jnt_dofadr[m.actuator_trnid[:, 0]]
        inertia = np.diag(full)[dof]
        omega = 2 * np.pi * self.config.servo_hz
        # light distal joints that carry the body in stance (ankles) need more than their own
        # inertia suggests: the stiffness never falls below strength / saturation error
        kp = np.maximum(omega ** 2 * inertia, self.torque_limit / self.config.servo_saturation)
        kv = 2 * self.config.servo_damping * np.sqrt(kp * inertia)
        m.actuator_gainprm[:, 0] = kp
        m.actuator_biasprm[:, 1] = -kp
        m.actuator_biasprm[:, 2] = -kv
        return kv

    # --- state ---------------------------------------------------------------------------------
    def _get_state(self) -> np.ndarray:
        mj = self._mj
        state = np.empty(mj.mj_stateSize(self.model, self._spec))
        mj.mj_getState(self.model, self.data, state, self._spec)
        return state

    def _set_state(self, state: np.ndarray) -> None:
        self._mj.mj_setState(self.model, self.data, state, self._spec)
        self._mj.mj_forward(self.model, self.data)

    def seed(self, qpos: np.ndarray, qvel: np.ndarray | None = None) -> None:
        """Put the character at ``qpos`` (and ``qvel``), out of the floor, and commit that state."""
        self.seed_state_from(qpos, np.zeros(self.nv) if qvel is None else qvel)
        self._committed = self._get_state()

    def _lowest_point(self) -> float:
        """Lowest z over the character's geoms (boxes, capsules, spheres)."""
        return self._lowest(self.data)

    def _lowest_of(self, qpos: np.ndarray) -> float:
        """Lowest z of the character's geoms at ``qpos`` (kinematics only; the simulation is left alone)."""
        rd = self.ref_data
        rd.qpos[:] = qpos
        self._mj.mj_kinematics(self.ref_model, rd)
        return self._lowest(rd)

    def reset(self) -> None:
        """Forget the committed state: the next :meth:`simulate` starts at its first valid frame."""
        self._committed = None
        self._glide_committed, self._glide_i_committed, self._last_out, self._last_ref = None, 0, None, None

    @property
    def committed(self) -> bool:
        return self._committed is not None

    # --- reference ---------------------------------------------------------------------------------
    def _reference_rates(self, ref: np.ndarray, valid: np.ndarray):
        """qvel and qacc of the reference by finite differences (zero where invalid)."""
        mj, m = self._mj, self.model
        n = len(ref)
        qvel = np.zeros((n, self.nv))
        fps = self.config.fps
        for k in range(n):
            a, b = max(k - 1, 0), min(k + 1, n - 1)
            if b == a or not (valid[a] and valid[b]):
                continue
            mj.mj_differentiatePos(m, qvel[k], (b - a) / fps, ref[a], ref[b])
        qacc = np.gradient(qvel, axis=0) * fps if n > 1 else np.zeros_like(qvel)
        return qvel, qacc

    def _valid(self, ref: np.ndarray, prev: np.ndarray | None) -> np.ndarray:
        """Frames that can be tracked: finite, and reached from the previous finite frame at a
        plausible speed (a jump makes that one frame invalid, not the rest of the window)."""
        ok = np.all(np.isfinite(ref), axis=1)
        cfg = self.config
        last = prev
        for k in range(len(ref)):
            if not ok[k]:
                continue
            if last is not None:
                dh = np.abs(ref[k, 7:] - last[7:]) * cfg.fps
                dr = np.linalg.norm(ref[k, :3] - last[:3]) * cfg.fps
                if dh.max() > cfg.max_hinge_speed or dr > cfg.max_root_speed:
                    ok[k] = False
            last = ref[k]
        return ok

    def _sites(self, data) -> np.ndarray:
        return data.site_xpos[self.site_ids].copy()

    # --- control ---------------------------------------------------------------------------------
    def _feedforward(self, q_ref, v_ref, a_ref):
        """Hinge feed-forward torques and the root wrench the floor cannot supply.

        ``mj_inverse`` (contacts off) gives the generalized force that realises the reference;
        its root part must come from outside. It is shared among the simulation's current
        floor contact points as point forces (least squares, then projected on the friction
        cone with a non-negative normal), so that only wrenches the feet can really push
        are assumed; the hinge torques are corrected by those forces through the contact
        Jacobians, and what the contacts cannot supply is left to the bounded residual.
        """
        mj, m, d, rd = self._mj, self.model, self.data, self.ref_data
        rd.qpos[:], rd.qvel[:], rd.qacc[:] = q_ref, v_ref, a_ref
        mj.mj_inverse(self.ref_model, rd)
        tau = rd.qfrc_inverse.copy()
        wrench = tau[:6].copy()
        points = self._contact_points()
        if points:
            jac = np.empty((3 * len(points), self.nv))
            for i, (pos, body) in enumerate(points):
                mj.mj_jac(m, d, self._jacp, None, pos, body)
                jac[3 * i:3 * i + 3] = self._jacp
            a_root = jac[:, :6].T                                   # (6, 3 P)
            reg = 1e-6 * np.eye(a_root.shape[1])
            force = np.linalg.solve(a_root.T @ a_root + reg, a_root.T @ wrench)
            force = _friction_cone(force.reshape(-1, 3), self.friction).ravel()
            contact_gen = jac.T @ force
            tau = tau - contact_gen
            wrench = wrench - contact_gen[:6]
        hinge = tau[6:] + self.kv * v_ref[6:]
        return np.clip(hinge, -self.torque_limit, self.torque_limit), wrench

    def _floor_contacts(self) -> tuple[np.ndarray, np.ndarray]:
        """Indices of the current contacts with the floor, and the body touching it in each."""
        d = self.data
        g1, g2 = d.contact.geom1, d.contact.geom2
        on_floor = np.flatnonzero((g1 == self.floor) | (g2 == self.floor))
        return on_floor, self.model.geom_bodyid[np.where(g1 == self.floor, g2, g1)[on_floor]]

    def _contact_points(self) -> list:
        """(position, body) of each current contact between a foot and the floor."""
        pos = self.data.contact.pos
        return [(pos[i].copy(), int(body)) for i, body in zip(*self._floor_contacts())
                if body in self.foot_bodies]

    def _residual(self, q_ref, v_ref, extra: np.ndarray, out: np.ndarray) -> np.ndarray:
        """Residual root wrench (world force, body-frame torque as the free joint's dofs), bounded;
        written into ``out`` (6,). Called every substep, so kept free of temporaries."""
        d = self.data
        q, v = d.qpos, d.qvel
        f = out[:3]
        np.subtract(q_ref[:3], q[:3], out=f)
        f *= self._kp_lin
        f += self._kd_lin * (v_ref[:3] - v[:3])
        f += extra[:3]
        self._mj.mju_subQuat(self._err, q_ref[3:7], q[3:7])   # body frame, like the free joint's dofs
        t = out[3:]
        np.multiply(self._err, self._kp_rot, out=t)
        t += self._kd_rot * (v_ref[3:6] - v[3:6])
        t += extra[3:]
        fn = math.sqrt(f @ f)
        if fn > self._fmax:
            f *= self._fmax / fn
        tn = math.sqrt(t @ t)
        if tn > self._tmax:
            t *= self._tmax / tn
        return out

    def _swing_feet(self, target: np.ndarray, target_vel: np.ndarray, out: np.ndarray) -> np.ndarray:
        """Hinge torques (nv - 6,) pulling each foot that does not touch the floor toward its
        reference ankle position ``target`` (2, 3; world) moving at ``target_vel`` (J^T F on the leg's
        hinges, F a PD at ``foot_hz`` on the leg's mass); written into ``out``."""
        mj, m, d = self._mj, self.model, self.data
        out[:] = 0.0
        touching = set(self._floor_contacts()[1].tolist())
        omega = 2 * np.pi * self.config.foot_hz
        for k, foot in enumerate(self._feet):
            if foot['bodies'] & touching:
                continue
            mj.mj_jacSite(m, d, self._jac_site, None, foot['site'])
            pos = d.site_xpos[foot['site']]
            vel = self._jac_site @ d.qvel
            force = foot['mass'] * (omega ** 2 * (target[k] - pos) + 2 * omega * (target_vel[k] - vel))
            out += self._jac_site[:, 6:].T @ force
        return out

    def _stance_feet(self, ref_data, out: np.ndarray) -> np.ndarray:
        """Servo target offsets (nu,) of the ankle strategy: for each foot on the floor in the
        simulation whose reference foot is on the floor too (within ``stance_foot_height``) with a
        sole within ``stance_foot_tilt`` of level, ``stance_foot`` times the rotation from the
        simulated foot to the reference's (world frame, ``ref_data`` at the reference pose),
        resolved on its ankle's pitch and roll hinges (least squares on their world axes); written
        into ``out``."""
        mj, d, cfg = self._mj, self.data, self.config
        out[:] = 0.0
        touching = set(self._floor_contacts()[1].tolist())
        for foot in self._feet:
            if not foot['bodies'] & touching:
                continue
            b = foot['body']
            # only where the reference stands on a near-level sole: turning a foot toward a heel
            # strike or a push-off lifts the body off the floor
            if ref_data.xmat[b][8] < self._min_up or foot['ref_lowest'](ref_data) > cfg.stance_foot_height:
                continue
            err = ref_data.xmat[b].reshape(3, 3) @ d.xmat[b].reshape(3, 3).T
            mj.mju_mat2Quat(self._quat, err.ravel())
            mj.mju_quat2Vel(self._rotvec, self._quat, 1.0)
            axes = d.xaxis[foot['joints']].T                       # (3, 2) world hinge axes
            delta = np.linalg.lstsq(axes, self._rotvec, rcond=None)[0]
            out[foot['actuators']] = cfg.stance_foot * delta
        return out

    # --- contacts ---------------------------------------------------------------------------------
    def contacts(self) -> list:
        """One ContactInfo per monitored body, from the current simulation state."""
        mj, m, d = self._mj, self.model, self.data
        acc = {b: [0.0, np.zeros(3), np.zeros(3)] for b in self.contact_bodies}
        f6 = np.zeros(6)
        for i in range(d.ncon):
            c = d.contact[i]
            if c.geom1 != self.floor and c.geom2 != self.floor:
                continue
            body = m.geom_bodyid[c.geom2 if c.geom1 == self.floor else c.geom1]
            if body not in acc:
                continue
            mj.mj_contactForce(m, d, i, f6)
            fn = max(float(f6[0]), 0.0)
            normal = np.array(c.frame[:3]) * (1.0 if c.geom1 == self.floor else -1.0)
            acc[body][0] += fn
            acc[body][1] += fn * np.array(c.pos)
            acc[body][2] += fn * normal
        out = []
        for name, body in zip(CONTACT_BODIES, self.contact_bodies):
            fn, p, n = acc[body]
            if fn > 1e-6:
                nn = n / max(np.linalg.norm(n), 1e-12)
                out.append(ContactInfo(name, True, fn, p / fn, nn))
            else:
                out.append(ContactInfo(name, False, 0.0, np.zeros(3), np.zeros(3)))
        return out

    # --- the loop ---------------------------------------------------------------------------------
    def _glide(self, out_prev, ref_prev, ref_k, q_seed, err: float):
        """The output's glide after a re-seed: (offset of position and hinges, root rotation offset,
        frames). The output continues from the previous frame as the reference moves and reaches the
        re-seeded character removing at most half the reference's motion per frame (at least 1 cm)."""
        want = out_prev.copy()
        want[:3] += ref_k[:3] - ref_prev[:3]
        want[7:] += ref_k[7:] - ref_prev[7:]
        offset = want - q_seed
        # rotation that takes the re-seeded root orientation to the continued one
        q_want = _qmul(_qmul(ref_k[3:7], _qconj(ref_prev[3:7])), out_prev[3:7])
        q_off = _qmul(q_want, _qconj(q_seed[3:7]))
        step = max(0.5 * float(np.linalg.norm(ref_k[:3] - ref_prev[:3])), 0.01)
        frames = int(min(self.config.reseed_blend, np.ceil(max(err, np.linalg.norm(offset[:3])) / step)))
        return offset, q_off / np.linalg.norm(q_off), frames

    @staticmethod
    def _glided(q: np.ndarray, glide, i: int) -> np.ndarray:
        offset, q_off, frames = glide
        w = 1.0 - i / frames
        out = q.copy()
        out[:3] += w * offset[:3]
        out[7:] += w * offset[7:]
        out[3:7] = _qmul(_qpow(q_off, w), q[3:7])
        return out

    def simulate(self, reference: np.ndarray, commit: int = 0, frames: int | None = None,
                 fallback: np.ndarray | None = None, tentative: bool = False,
                 contacts: bool = True) -> TrackResult:
        """Track (N, nq) reference frames from the committed state; commit the first ``commit``.

        ``frames`` (default all N, at least ``commit``): simulate only the first ``frames``; the
        later reference frames then only shape the reference's velocities and accelerations at
        the end of the simulated ones, so those frames come out exactly as in a simulation of all
        N (a commit needs only its committed frames). The result holds ``frames`` frames.

        ``fallback`` ((N, nq), with ``commit`` > 0): a second reference for the same frames. When
        a committed frame of ``reference`` fails, ``fallback`` is simulated from the same committed
        state, and if it tracks every committed frame it is committed instead (the result's
        ``fallback`` is then True); otherwise the first simulation stands.

        ``tentative`` (with ``commit`` > 0): commit only a simulation that tracks every committed
        frame; when none does, the committed state stays as it was and the result's ``committed``
        is False (the frames are the first simulation's). A caller that has a fallback only at a
        cost sends it then, in a second call: the first simulation comes out the same again (the
        simulation is deterministic from the committed state).

        ``contacts`` False: the result's ``contacts`` is left empty (a caller that needs the motion
        alone, such as a guided denoising step, saves making each frame's list); the frames are
        the same."""
        if fallback is not None:
            ref, fallback = np.asarray(reference), np.asarray(fallback)
            if fallback.shape != ref.shape:
                raise ValueError(f'fallback must have the reference\'s shape {ref.shape}, got {fallback.shape}')
        tentative = tentative and commit > 0
        if (fallback is None or commit == 0) and not tentative:
            return self._simulate(reference, commit, frames, contacts)
        before = self._state()
        first = self._simulate(reference, commit, frames, contacts)
        if first.success[:commit].all():
            return first
        after = self._state()
        if fallback is not None:
            self._restore(before)
            other = self._simulate(fallback, commit, frames, contacts)
            if other.success[:commit].all():
                other.fallback = True
                return other
        if tentative:
            self._restore(before)
            first.committed = False
        else:
            self._restore(after)
        return first

    def _state(self) -> tuple:
        """What a commit moves on: the committed simulation state and the output's glide."""
        return (self._committed, self._glide_committed, self._glide_i_committed, self._last_out, self._last_ref)

    def _restore(self, state: tuple) -> None:
        (self._committed, self._glide_committed, self._glide_i_committed, self._last_out,
         self._last_ref) = state

    def _simulate(self, reference: np.ndarray, commit: int, frames: int | None,
                  want_contacts: bool = True) -> TrackResult:
        mj, m, d, cfg = self._mj, self.model, self.data, self.config
        ref = np.array(reference, dtype=np.float64, copy=True)
        if ref.ndim != 2 or ref.shape[1] != self.nq:
            raise ValueError(f'reference must be (N, {self.nq}), got {ref.shape}')
        if not 0 <= commit <= len(ref):
            raise ValueError(f'commit must be within 0..{len(ref)}, got {commit}')
        n = len(ref) if frames is None else int(frames)
        if frames is not None and not max(commit, 1) <= n <= len(ref):
            raise ValueError(f'frames must be within {max(commit, 1)}..{len(ref)}, got {frames}')
        prev = None
        fresh = self._committed is None
        if fresh:
            if not np.any(np.all(np.isfinite(ref), axis=1)):
                raise ValueError('the reference has no finite frame to start from')
        else:
            self._set_state(self._committed)
            prev = d.qpos.copy()
        valid = self._valid(ref, prev)
        # hold the last valid reference over invalid frames
        last = prev if prev is not None else ref[np.argmax(valid)]
        for k in range(len(ref)):
            if valid[k]:
                last = ref[k]
            else:
                ref[k] = last
        ref_qvel, ref_qacc = self._reference_rates(ref, valid)
        if fresh:                       # start moving as the reference does
            first = int(np.argmax(valid))
            self.seed(ref[first], ref_qvel[first])
        out_q = np.empty((n, self.nq))
        shown = np.empty((n, self.nq))          # the published output (out_q, glided after a re-seed)
        out_j = np.empty((n, len(JOINTS), 3))
        success = np.zeros(n, dtype=bool)
        errors = np.zeros(n)
        reasons, contacts = [], []
        residuals = np.zeros((n, 6))
        resets = 0
        committed = self._committed if commit == 0 else None
        glide, glide_i = (self._glide_committed if not fresh else None), self._glide_i_committed
        committed_glide = (self._glide_committed, self._glide_i_committed, self._last_out, self._last_ref)
        last_out, last_ref = (self._last_out, self._last_ref) if not fresh else (None, None)
        prev_ref = prev if prev is not None else ref[0]
        res = np.zeros(6)
        feet = cfg.foot_hz > 0
        level = cfg.stance_foot > 0
        level_ctrl = np.zeros(m.nu)
        if feet:
            swing = np.zeros(self.nv - 6)
            ankles = [f['site'] for f in self._feet]
            rd = self.ref_data
            rd.qpos[:] = last_ref if last_ref is not None else ref[0]     # the previous reference frame
            mj.mj_kinematics(self.ref_model, rd)
            foot_prev = rd.site_xpos[ankles].copy()
        for k in range(n):
            if cfg.feedforward:
                hinge_ff, extra = self._feedforward(ref[k], ref_qvel[k], ref_qacc[k])
            else:
                hinge_ff, extra = np.zeros(self.nv - 6), np.zeros(6)
            d.qfrc_applied[6:] = hinge_ff
            # the reference frame's sites: the tracking error's, and the swing feet's targets
            rd = self.ref_data
            rd.qpos[:] = ref[k]
            mj.mj_kinematics(self.ref_model, rd)
            ref_sites = self._sites(rd)
            if level:
                self._stance_feet(rd, level_ctrl)
            if feet:
                foot_ref = rd.site_xpos[ankles].copy()
                foot_vel = (foot_ref - foot_prev) * cfg.fps
                foot_prev = foot_ref
            # servo targets move linearly from the previous frame's reference to this one's
            c0 = np.clip(prev_ref[7:], self.ctrl_lo, self.ctrl_hi)
            dc = (np.clip(ref[k, 7:], self.ctrl_lo, self.ctrl_hi) - c0) / cfg.substeps
            qr, vr = ref[k], ref_qvel[k]
            for s in range(1, cfg.substeps + 1):
                np.add(c0, s * dc, out=d.ctrl)
                if level:
                    d.ctrl += level_ctrl          # MuJoCo clamps the targets to their ranges
                d.qfrc_applied[:6] = self._residual(qr, vr, extra, res)
                if feet:
                    # the reference foot moves linearly over the frame, like the servo targets
                    goal = foot_ref - (1.0 - s / cfg.substeps) * foot_vel / cfg.fps
                    np.clip(hinge_ff + self._swing_feet(goal, foot_vel, swing), -self.torque_limit,
                            self.torque_limit, out=d.qfrc_applied[6:])
                residuals[k] += res
                mj.mj_step(m, d)
            residuals[k] /= cfg.substeps
            prev_ref = ref[k]
            sites = self._sites(d)
            ok_state = np.all(np.isfinite(d.qpos)) and np.all(np.isfinite(d.qvel)) and \
                d.warning[mj.mjtWarning.mjWARN_BADQACC].number == 0
            err = float(np.linalg.norm(sites - ref_sites, axis=1).mean()) if ok_state else np.inf
            reason = 'ok'
            if not valid[k]:
                reason = 'invalid_reference'
            elif not ok_state:
                reason = 'unstable'
            elif err > cfg.fail_error:
                reason = 'tracking_error'
            elif d.qpos[2] < cfg.fall_height * ref[k, 2]:
                reason = 'fall'
            if reason in ('unstable', 'tracking_error', 'fall'):
                d.warning[mj.mjtWarning.mjWARN_BADQACC].number = 0
                self.seed_state_from(ref[k], ref_qvel[k])
                resets += 1
                sites = ref_sites       # err stays the error that failed the frame, not the re-seeded one
                glide = None
                if cfg.reseed_blend > 0 and last_out is not None and np.linalg.norm(last_out[:3] - d.qpos[:3]) < 1.0:
                    glide, glide_i = self._glide(last_out, last_ref, ref[k], d.qpos.copy(),
                                                 err if np.isfinite(err) else 0.0), 0
            out_q[k] = d.qpos
            shown[k] = d.qpos
            if glide is not None:
                if glide_i < glide[2]:
                    shown[k] = self._glided(d.qpos, glide, glide_i)
                    # the glide stays out of the floor, and on it while the character stands there
                    # (a glide toward a floating reference would otherwise lift the feet off it)
                    low, sim_low = self._lowest_of(shown[k]), self._lowest_of(d.qpos)
                    shown[k, 2] += (max(sim_low, 0.0) - low if sim_low < GLIDE_STANDS
                                    else max(0.0, -low))
                    glide_i += 1
                if glide_i >= glide[2]:
                    glide = None
            last_out, last_ref = shown[k].copy(), ref[k].copy()
            out_j[k] = sites if reason != 'unstable' else ref_sites
            errors[k] = err if np.isfinite(err) else -1.0
            success[k] = reason == 'ok'
            reasons.append(reason)
            if want_contacts:
                contacts.append(self.contacts())
            if k + 1 == commit:
                committed = self._get_state()
                committed_glide = (glide, glide_i, last_out, last_ref)
        self._committed = committed
        self._glide_committed, self._glide_i_committed, self._last_out, self._last_ref = committed_glide
        return TrackResult(out_q, out_j, success, errors, reasons, contacts, resets, residuals, shown)

    def seed_state_from(self, qpos: np.ndarray, qvel: np.ndarray) -> None:
        """Re-seed the simulation (not the committed state) from a reference frame, lifted so
        that nothing starts inside the floor (a penetrating start explodes the contacts), and with
        ``reseed_on_floor`` lowered onto it when the reference floats."""
        mj, d = self._mj, self.data
        mj.mj_resetData(self.model, d)
        d.qpos[:] = qpos
        d.qvel[:] = qvel
        d.ctrl[:] = np.clip(qpos[7:], self.ctrl_lo, self.ctrl_hi)
        mj.mj_kinematics(self.model, d)
        low = self._lowest_point()
        if low < 0.0 or self.config.reseed_on_floor:
            d.qpos[2] += -low + 1e-3
        mj.mj_forward(self.model, d)
