"""Retargeting of the physguide humanoid's motion onto a humanoid robot, with mink (ROS-free).

Per frame, the humanoid's body frames come from MuJoCo kinematics of its qpos; they become
targets for robot frames (:mod:`.mapping` says which):

* pelvis: position scaled by ``s_leg`` (robot pelvis height over the human's, both standing),
  orientation as the human's;
* torso (and head, where mapped): orientation as the human's upper trunk (head);
* feet (sole points): position scaled by ``s_leg``, orientation as the human's foot;
* hands (palm points), relative to the robot's torso (:class:`mink.RelativeFrameTask`, so that
  a hand out of reach bends the arm, not the legs): the robot's shoulder plus ``s_arm`` times
  the human's shoulder-to-palm vector, in the torso frame the human's torso orientation gives
  (``s_arm``: robot arm length over the human's); orientation as the human's hand, relative to
  the torso.

Orientations carry the rotation between the human's and the robot's frames in the rest pose
(the mapping's ``rest_pose``), so the rest pose maps onto the rest pose. A posture task pulls
toward ``rest_pose`` where tasks leave freedom. mink solves each step as a QP (solver daqp)
with the robot's joint ranges (:class:`mink.ConfigurationLimit`) and velocity limits as hard
inequalities: a frame is at least ``iterations`` QP steps, warm-started from the previous frame,
and all steps of a frame together move no joint further than its velocity limit times the frame
period (:class:`FrameVelocityLimit`), so the output never moves a joint faster than its limit,
however many steps a frame takes. While the human foot is in contact, the robot's sole point is pinned, as an
equality constraint of the QP, where it touched down (on z = 0), so it does not slide; should
that QP be infeasible the pins become heavy tasks for that step.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from pathlib import Path

import mink
import numpy as np

from ..humanoid import BodyDims, Humanoid
from .mapping import (SIDES, RobotMapping, RobotModelError, RobotRetargetError, load_mapping,
                      load_robot_spec, resolve_model_path)

#: Human body standing for each role (canonical body names of :mod:`physguide_physics.humanoid`).
HUMAN_BODIES = {'pelvis': 'pelvis', 'torso': 'spine3', 'head': 'head', 'left_foot': 'left_ankle',
                'right_foot': 'right_ankle', 'left_hand': 'left_wrist', 'right_hand': 'right_wrist'}
EFFECTORS = ('left_foot', 'right_foot', 'left_hand', 'right_hand')


@dataclass(frozen=True)
class RetargetConfig:
    """Settings of :class:`RobotRetargeter` (the robot-specific ones are in the mapping)."""

    fps: float = 30.0               #: frame rate of the input (Hz); sets the per-frame velocity bound
    iterations: int = 3             #: QP steps per frame ...
    max_iterations: int = 10        #: ... and up to this many while a stance pin is off by more than
    pin_tolerance: float = 0.001    #: this (m), e.g. at touch-down
    first_iterations: int = 60      #: QP steps for the first frame (from the rest pose, no velocity bound)
    damping: float = 1e-3           #: Levenberg-Marquardt damping of every QP
    velocity_scale: float = 1.0     #: fraction of the mapping's velocity limits to allow
    pin_stance_feet: bool = True    #: pin the sole of a foot in human contact where it touched down
    pin_cost: float = 100.0         #: weight of a pin when it has to be a task (infeasible QP)
    contact_height: float = 0.03    #: without contact flags: a sole lower than this (m) ...
    contact_speed: float = 0.25     #: ... moving slower than this horizontally (m/s) is in contact


@dataclass
class RobotFrame:
    """One retargeted frame."""

    qpos: np.ndarray                #: (nq,) robot generalized coordinates (free base first)
    joints: np.ndarray              #: (n,) joint angles in :attr:`RobotRetargeter.joint_names` order
    effector_error: np.ndarray      #: (4,) m, robot effector to its scaled human target (feet, hands)
    soles: np.ndarray               #: (2, 3) robot sole points (left, right), world
    stance: np.ndarray              #: (2,) bool, foot pinned in this frame
    fallback: bool                  #: the pins had to be tasks in some step of this frame
    solve_s: float                  #: wall time of the solve (s)


@dataclass
class ClipRetarget:
    """A whole clip retargeted (:meth:`RobotRetargeter.retarget_clip`)."""

    qpos: np.ndarray                #: (F, nq)
    joints: np.ndarray              #: (F, n)
    effector_error: np.ndarray      #: (F, 4) m
    soles: np.ndarray               #: (F, 2, 3)
    stance: np.ndarray              #: (F, 2) bool
    solve_s: np.ndarray             #: (F,) s
    fallbacks: int


class _PointTask:
    """Position of a site in the world as a mink task: error p - p*, Jacobian dp/dq (world frame).

    Used as an equality constraint of the QP (a stance pin), or as a task with ``cost``."""

    def __init__(self, model, site: int):
        self.site = site
        self.target = np.zeros(3)
        self.gain = 1.0
        self.cost = np.ones(3)
        self._jac = np.zeros((3, model.nv))

    def compute_error(self, configuration) -> np.ndarray:
        return configuration.data.site_xpos[self.site] - self.target

    def compute_jacobian(self, configuration) -> np.ndarray:
        import mujoco
        mujoco.mj_jacSite(configuration.model, configuration.data, self._jac, None, self.site)
        return self._jac.copy()

    def compute_qp_residual(self, configuration):
        err, jac = self.compute_error(configuration), self.compute_jacobian(configuration)
        return self.cost[:, None] * jac, self.cost * (-self.gain * err), 0.0


class FrameVelocityLimit(mink.Limit):
    """Hard bound on how far each joint moves within one frame, over all its QP steps:
    ``|q + dq - q_start| <= v_max T`` per joint (T the frame period), so the velocity limit holds
    between output frames whatever the number of steps."""

    def __init__(self, nv: int, qadr: np.ndarray, vadr: np.ndarray, limit: np.ndarray):
        self.qadr, self.limit = qadr, np.asarray(limit, float)
        proj = np.zeros((len(vadr), nv))
        proj[np.arange(len(vadr)), vadr] = 1.0
        self.G = np.vstack([proj, -proj])
        self.start = np.zeros(len(qadr))
        self.period = 1.0

    def begin(self, qpos: np.ndarray, period: float) -> None:
        """Start a frame at ``qpos`` lasting ``period`` seconds."""
        self.start = qpos[self.qadr].copy()
        self.period = period

    def compute_qp_inequalities(self, configuration, dt):
        del dt   # the bound is per frame, not per step
        moved = configuration.data.qpos[self.qadr] - self.start
        room = self.limit * self.period
        # never negative: float round-off must not make the QP infeasible
        return mink.limits.Constraint(G=self.G, h=np.concatenate([np.maximum(room - moved, 0.0),
                                                                  np.maximum(room + moved, 0.0)]))


class HumanKinematics:
    """Body frames of the humanoid from its qpos (MuJoCo kinematics of its own model)."""

    def __init__(self, humanoid: Humanoid):
        import mujoco
        self._mj = mujoco
        self.humanoid = humanoid
        self.model = humanoid.model()
        self.data = mujoco.MjData(self.model)
        body = lambda n: mujoco.mj_name2id(self.model, mujoco.mjtObj.mjOBJ_BODY, n)   # noqa: E731
        self.ids = {role: body(name) for role, name in HUMAN_BODIES.items()}
        self.shoulders = {s: body(f'{s}_shoulder') for s in SIDES}
        self.elbows = {s: body(f'{s}_elbow') for s in SIDES}
        #: points of the roles in their body frames: sole below the ankle, palm halfway along the hand
        self.offsets = {role: np.zeros(3) for role in HUMAN_BODIES}
        for s in SIDES:
            self.offsets[f'{s}_foot'] = np.array([0.0, 0.0, -humanoid.dims.ankle_height])
            self.offsets[f'{s}_hand'] = 0.5 * humanoid.dims.offset(f'{s}_hand')

    def frames(self, qpos: np.ndarray) -> tuple[dict, dict]:
        """({role: (position (3,), rotation (3, 3))}, {side: shoulder position (3,)}) at ``qpos``."""
        d = self.data
        d.qpos[:] = qpos
        self._mj.mj_kinematics(self.model, d)
        out = {}
        for role, i in self.ids.items():
            rot = d.xmat[i].reshape(3, 3).copy()
            out[role] = (d.xpos[i] + rot @ self.offsets[role], rot)
        return out, {s: d.xpos[i].copy() for s, i in self.shoulders.items()}

    def arm_length(self, side: str) -> float:
        """Shoulder to elbow to palm in the rest pose (m)."""
        frames, shoulders = self.frames(self.humanoid.rest_qpos())
        elbow = self.data.xpos[self.elbows[side]]
        return float(np.linalg.norm(elbow - shoulders[side]) + np.linalg.norm(frames[f'{side}_hand'][0] - elbow))


def _lowest_point(model, data, body: int) -> float:
    """Lowest world z of a body's collision geoms (all its geoms when none collide)."""
    import mujoco
    from ..humanoid import geom_lowest_z
    geoms = [g for g in range(model.ngeom) if model.geom_bodyid[g] == body]
    colliding = [g for g in geoms if model.geom_contype[g] or model.geom_conaffinity[g]]
    low = np.inf
    primitives = {int(mujoco.mjtGeom.mjGEOM_SPHERE), int(mujoco.mjtGeom.mjGEOM_CAPSULE),
                  int(mujoco.mjtGeom.mjGEOM_BOX)}
    for g in colliding or geoms:
        if int(model.geom_type[g]) == int(mujoco.mjtGeom.mjGEOM_MESH):
            mesh = model.geom_dataid[g]
            start, n = model.mesh_vertadr[mesh], model.mesh_vertnum[mesh]
            verts = model.mesh_vert[start:start + n] @ data.geom_xmat[g].reshape(3, 3).T + data.geom_xpos[g]
            low = min(low, float(verts[:, 2].min()))
        elif int(model.geom_type[g]) in primitives:
            low = min(low, geom_lowest_z(model, data, g))
    if not np.isfinite(low):
        raise RobotModelError(f'body {model.body(body).name!r} has no geometry to find its sole from; '
                              f'give the foot an offset in the mapping')
    return low


def _yaw_only(rot: np.ndarray) -> np.ndarray:
    """The rotation about z with the same heading (x axis projected on the floor)."""
    x = rot[:, 0]
    yaw = np.arctan2(x[1], x[0])
    c, s = np.cos(yaw), np.sin(yaw)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


class RobotRetargeter:
    """Humanoid qpos -> robot qpos, frame by frame (keeps the warm start and the stance pins).

    ``mapping``: a :class:`RobotMapping` or a shipped name / mapping file; ``model``: robot MJCF
    path (default: the mapping's, in the data folder); ``xml``: MJCF text instead of a file.
    """

    def __init__(self, mapping: RobotMapping | str, humanoid: Humanoid, model: str | Path | None = None,
                 config: RetargetConfig = RetargetConfig(), xml: str | None = None,
                 data_dir: str | Path | None = None):
        import mujoco
        self._mj, self._mink = mujoco, mink
        if not isinstance(mapping, RobotMapping):
            mapping = load_mapping(mapping)
        if min(config.iterations, config.first_iterations, config.max_iterations) < 1 or config.fps <= 0:
            raise RobotRetargetError('iterations, max_iterations, first_iterations and fps must be positive')
        if not 0 < config.velocity_scale <= 1:
            raise RobotRetargetError(f'velocity_scale must be in (0, 1], got {config.velocity_scale}')
        self.mapping, self.config, self.humanoid = mapping, config, humanoid
        path = None if xml is not None else resolve_model_path(mapping, model, data_dir)
        self.model_path = str(path) if path is not None else '<inline MJCF>'
        spec, probe = load_robot_spec(mapping, path, xml)
        free = probe.body_jntadr[probe.body(mapping.frames['pelvis'].body).id]
        self.joint_ids = [j for j in range(probe.njnt) if j != free]
        self.joint_names = tuple(probe.joint(j).name for j in self.joint_ids)
        unknown = sorted(set(mapping.rest_pose) | set(mapping.velocity_limits) - set(self.joint_names))
        unknown = [j for j in unknown if j not in self.joint_names]
        if unknown:
            raise RobotModelError(f'mapping {mapping.source} names joints the robot model {self.model_path} '
                                  f'lacks: {", ".join(unknown)}')
        # rest pose, with the feet's sole points found at it
        rest = probe.qpos0.copy()
        for name, angle in mapping.rest_pose.items():
            rest[probe.jnt_qposadr[probe.joint(name).id]] = angle
        pdata = mujoco.MjData(probe)
        pdata.qpos[:] = rest
        mujoco.mj_kinematics(probe, pdata)
        offsets = {}
        for role, fm in mapping.frames.items():
            offsets[role] = np.asarray(fm.offset, float)
            if role.endswith('_foot') and not np.any(offsets[role]):
                b = probe.body(fm.body).id
                offsets[role] = np.array([0.0, 0.0, _lowest_point(probe, pdata, b) - pdata.xpos[b][2]])
                offsets[role] = pdata.xmat[b].reshape(3, 3).T @ offsets[role]
        for role, fm in mapping.frames.items():
            spec.body(fm.body).add_site(name=f'physguide_{role}', pos=offsets[role].tolist())
        try:
            self.model = spec.compile()
        except Exception as err:  # noqa: BLE001
            raise RobotModelError(f'robot model {self.model_path}: does not compile with the mapping sites: '
                                  f'{err}') from None
        m = self.model
        self.qadr = np.array([m.jnt_qposadr[j] for j in self.joint_ids])
        self.vadr = np.array([m.jnt_dofadr[j] for j in self.joint_ids])
        limited = np.array([bool(m.jnt_limited[j]) for j in self.joint_ids])
        rng = np.array([m.jnt_range[j] for j in self.joint_ids]).reshape(-1, 2)
        self.lower = np.where(limited, rng[:, 0], -np.inf)
        self.upper = np.where(limited, rng[:, 1], np.inf)
        self.velocity_limit = np.array([mapping.velocity_limits.get(n, mapping.velocity_default)
                                        for n in self.joint_names]) * config.velocity_scale
        self.sites = {role: mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_SITE, f'physguide_{role}')
                      for role in mapping.frames}
        self.arm_bodies = {s: (m.body(sh).id, m.body(el).id) for s, (sh, el) in mapping.arms.items()}
        self.human = HumanKinematics(humanoid)

        # rest pose on the floor: lowest sole at z = 0
        self.rest_qpos = rest.copy()
        data = mujoco.MjData(m)
        data.qpos[:] = rest
        mujoco.mj_kinematics(m, data)
        sole_z = min(data.site_xpos[self.sites[f'{s}_foot']][2] for s in SIDES)
        self.rest_qpos[2] -= sole_z
        data.qpos[:] = self.rest_qpos
        mujoco.mj_kinematics(m, data)
        pelvis_site = self.sites['pelvis']
        human_rest, _ = self.human.frames(humanoid.rest_qpos())
        human_soles = np.mean([human_rest[f'{s}_foot'][0][2] for s in SIDES])
        #: robot pelvis height over the human's, both standing (soles on the floor)
        self.leg_scale = float(data.site_xpos[pelvis_site][2] / (human_rest['pelvis'][0][2] - human_soles))
        robot_arm = []
        for s in SIDES:
            sh, el = self.arm_bodies[s]
            robot_arm.append(np.linalg.norm(data.xpos[el] - data.xpos[sh])
                             + np.linalg.norm(data.site_xpos[self.sites[f'{s}_hand']] - data.xpos[el]))
        #: robot arm length over the human's (shoulder, elbow, palm in the rest poses)
        self.arm_scale = float(np.mean(robot_arm) / np.mean([self.human.arm_length(s) for s in SIDES]))
        #: rest-pose rotation of each robot frame relative to the human's: R_robot = R_human @ offset
        self.rot_offset = {role: human_rest[role][1].T @ data.site_xmat[sid].reshape(3, 3)
                           for role, sid in self.sites.items()}

        self.configuration = mink.Configuration(m, self.rest_qpos.copy())
        torso = self.sites['torso']
        rot_t, pos_t = data.site_xmat[torso].reshape(3, 3), data.site_xpos[torso]
        #: shoulder positions in the robot's torso frame (rest pose; the shoulders hang on the torso)
        self.shoulder_in_torso = {s: rot_t.T @ (data.xpos[self.arm_bodies[s][0]] - pos_t) for s in SIDES}
        self.tasks = {}
        for role, fm in mapping.frames.items():
            if role.endswith('_hand'):
                self.tasks[role] = mink.RelativeFrameTask(f'physguide_{role}', 'site', 'physguide_torso', 'site',
                                                          position_cost=fm.position_cost,
                                                          orientation_cost=fm.orientation_cost, lm_damping=1.0)
            else:
                self.tasks[role] = mink.FrameTask(f'physguide_{role}', 'site', position_cost=fm.position_cost,
                                                  orientation_cost=fm.orientation_cost, lm_damping=1.0)
        self.posture = mink.PostureTask(m, cost=mapping.posture_cost)
        self.posture.set_target(self.rest_qpos)
        self.pins = {s: _PointTask(m, self.sites[f'{s}_foot']) for s in SIDES}
        self.limits = [mink.ConfigurationLimit(m)]
        self.frame_velocity = FrameVelocityLimit(m.nv, self.qadr, self.vadr, self.velocity_limit)
        self.reset()

    # --- state -----------------------------------------------------------------------------------

    def reset(self) -> None:
        """Forget the warm start, the pins and the contact history (next frame starts from rest)."""
        self._started = False
        self._pinned = {s: False for s in SIDES}
        self._last_soles = None

    @property
    def nq(self) -> int:
        return self.model.nq

    def joints_of(self, qpos: np.ndarray) -> np.ndarray:
        return np.asarray(qpos)[..., self.qadr]

    # --- targets ---------------------------------------------------------------------------------

    def _targets(self, frames: dict, shoulders: dict) -> dict:
        """Role -> (position, rotation) targets: world, hands in the robot's torso frame."""
        out = {}
        torso_rot = frames['torso'][1] @ self.rot_offset['torso']
        for role in self.mapping.frames:
            pos, rot = frames[role]
            target_rot = rot @ self.rot_offset[role]
            if role.endswith('_hand'):
                side = role.split('_')[0]
                rel = self.shoulder_in_torso[side] + torso_rot.T @ (self.arm_scale * (pos - shoulders[side]))
                out[role] = [rel, torso_rot.T @ target_rot]
            else:
                out[role] = [self.leg_scale * pos, target_rot]
        return out

    def _set_target(self, role: str, pos: np.ndarray, rot: np.ndarray) -> None:
        quat = np.empty(4)
        self._mj.mju_mat2Quat(quat, np.ascontiguousarray(rot).ravel())
        self.tasks[role].set_target(self._mink.SE3(wxyz_xyz=np.concatenate([quat, pos])))

    def contacts_from_soles(self, frames: dict, dt: float) -> np.ndarray:
        """(2,) contact flags from the human's sole height and horizontal speed (no flags given)."""
        soles = np.array([frames[f'{s}_foot'][0] for s in SIDES])
        speed = (np.zeros(2) if self._last_soles is None
                 else np.linalg.norm(soles[:, :2] - self._last_soles[:, :2], axis=1) / dt)
        self._last_soles = soles
        return (soles[:, 2] < self.config.contact_height) & (speed < self.config.contact_speed)

    # --- solving ---------------------------------------------------------------------------------

    def step(self, human_qpos: np.ndarray, contacts: np.ndarray | None = None) -> RobotFrame:
        """Retarget one frame of humanoid qpos; ``contacts``: (2,) bool, left and right foot in contact
        (None: from the human's sole height and speed). Raises RobotRetargetError for non-finite input."""
        mj, mink, cfg = self._mj, self._mink, self.config
        t0 = time.perf_counter()
        q_h = np.asarray(human_qpos, dtype=np.float64)
        if q_h.shape != (self.human.model.nq,):
            raise RobotRetargetError(f'expected humanoid qpos of shape ({self.human.model.nq},), got {q_h.shape}')
        if not np.all(np.isfinite(q_h)):
            raise RobotRetargetError('humanoid qpos has NaN or infinite values')
        frames, shoulders = self.human.frames(q_h)
        dt = 1.0 / cfg.fps
        if contacts is None:
            contacts = self.contacts_from_soles(frames, dt)
        contacts = np.asarray(contacts, bool).reshape(2)
        targets = self._targets(frames, shoulders)
        conf = self.configuration
        first = not self._started
        if first:
            q0 = self.rest_qpos.copy()
            q0[:2] = targets['pelvis'][0][:2]
            q0[3:7] = 0.0
            mj.mju_mat2Quat(q0[3:7], np.ascontiguousarray(_yaw_only(frames['pelvis'][1])).ravel())
            conf.update(q0)
            self._pinned = {s: False for s in SIDES}
        # stance: pin a foot in contact where its sole is now, on the floor
        for k, s in enumerate(SIDES):
            if cfg.pin_stance_feet and contacts[k] and not first:
                if not self._pinned[s]:
                    p = conf.data.site_xpos[self.sites[f'{s}_foot']].copy()
                    self.pins[s].target = np.array([p[0], p[1], 0.0])
                    self._pinned[s] = True
            else:
                self._pinned[s] = False
        for role, (pos, rot) in targets.items():
            if role.endswith('_foot') and self._pinned[role.split('_')[0]]:
                rot = _yaw_only(rot)
            self._set_target(role, pos, rot)
        fm = self.mapping.frames
        for s in SIDES:
            self.tasks[f'{s}_foot'].set_position_cost(0.0 if self._pinned[s] else fm[f'{s}_foot'].position_cost)
        pins = [self.pins[s] for s in SIDES if self._pinned[s]]
        tasks = [*self.tasks.values(), self.posture]
        least, most = ((cfg.first_iterations, cfg.first_iterations) if first
                       else (cfg.iterations, max(cfg.iterations, cfg.max_iterations)))
        self.frame_velocity.begin(conf.data.qpos, dt)
        limits = self.limits if first else [*self.limits, self.frame_velocity]
        fallback = False
        for it in range(most):
            try:
                vel = mink.solve_ik(conf, tasks, dt, solver='daqp', damping=cfg.damping, limits=limits,
                                    constraints=pins or None)
            except mink.NoSolutionFound:
                fallback = True
                for p in pins:
                    p.cost = np.full(3, cfg.pin_cost)
                vel = mink.solve_ik(conf, [*tasks, *pins], dt, solver='daqp', damping=cfg.damping,
                                    limits=limits)
                for p in pins:
                    p.cost = np.ones(3)
            conf.integrate_inplace(vel, dt)
            if it + 1 >= least and all(np.linalg.norm(p.compute_error(conf)) <= cfg.pin_tolerance for p in pins):
                break
        q = conf.data.qpos
        q[self.qadr] = np.clip(q[self.qadr], self.lower, self.upper)    # float round-off at a limit
        conf.update()
        self._started = True
        return RobotFrame(q.copy(), q[self.qadr].copy(), self._effector_error(targets), self._soles(),
                          np.array([self._pinned[s] for s in SIDES]), fallback, time.perf_counter() - t0)

    def _soles(self) -> np.ndarray:
        return np.array([self.configuration.data.site_xpos[self.sites[f'{s}_foot']] for s in SIDES])

    def _effector_error(self, targets: dict) -> np.ndarray:
        """Feet: world distance to the scaled target; hands: distance in the robot's torso frame."""
        d = self.configuration.data
        torso = self.sites['torso']
        rot_t, pos_t = d.site_xmat[torso].reshape(3, 3), d.site_xpos[torso]
        out = np.empty(len(EFFECTORS))
        for k, role in enumerate(EFFECTORS):
            pos = d.site_xpos[self.sites[role]]
            if role.endswith('_hand'):
                pos = rot_t.T @ (pos - pos_t)
            out[k] = np.linalg.norm(pos - targets[role][0])
        return out

    def retarget_clip(self, qpos: np.ndarray, contacts: np.ndarray | None = None) -> ClipRetarget:
        """Every frame of (F, nq) humanoid qpos, from a reset; ``contacts``: (F, 2) bool or None."""
        self.reset()
        frames = [self.step(q, None if contacts is None else contacts[f]) for f, q in enumerate(qpos)]
        return ClipRetarget(np.array([f.qpos for f in frames]), np.array([f.joints for f in frames]),
                            np.array([f.effector_error for f in frames]), np.array([f.soles for f in frames]),
                            np.array([f.stance for f in frames]), np.array([f.solve_s for f in frames]),
                            int(sum(f.fallback for f in frames)))
