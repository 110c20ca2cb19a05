"""Robot mappings: which bodies of a robot MJCF stand for the human's pelvis, torso, feet and hands.

A mapping is a small YAML file (``config/<robot>.yaml`` in this package for the shipped
robots, or any file of the same form)::

    name: g1
    model: robots/g1/g1_29dof.xml      # relative to the data folder, or absolute
    frames:                            # role -> robot body
      pelvis: {body: pelvis, position_cost: 1.0, orientation_cost: 1.0}
      torso: {body: torso_link, orientation_cost: 1.0}
      left_foot: {body: left_ankle_roll_link, position_cost: 10.0, orientation_cost: 1.0}
      left_hand: {body: left_wrist_yaw_link, offset: [0.08, 0, 0], position_cost: 3.0}
      ...                              # right_foot, right_hand; head is optional
    arms:                              # shoulder and elbow bodies, for the arm-length scale
      left: {shoulder: left_shoulder_pitch_link, elbow: left_elbow_link}
      right: {...}
    rest_pose: {left_elbow_joint: 1.5708}   # the human rest pose on the robot (others 0)
    posture_cost: 0.05
    velocity_limits: {default: 10.0, waist_roll_joint: 4.0}   # rad/s
    remove_bodies: []                  # bodies deleted before compiling (dummies)

Roles: ``pelvis``, ``torso``, ``head``, ``left_foot``, ``right_foot``, ``left_hand``,
``right_hand``; all but ``head`` are required. A foot's ``offset`` is its sole point; when it is
not given, the point on the sole plane below the foot body's origin is used (the lowest point
of the foot's collision geoms in the rest pose, where the shipped robots stand flat-footed). Loading the robot model
(:func:`load_robot_model`) checks that every body the mapping names exists and raises
:class:`MissingBodiesError` listing the absent ones otherwise.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

CONFIG_DIR = Path(__file__).resolve().parent / 'config'
SHIPPED = ('g1', 'h1')
ROLES = ('pelvis', 'torso', 'head', 'left_foot', 'right_foot', 'left_hand', 'right_hand')
REQUIRED_ROLES = tuple(r for r in ROLES if r != 'head')
SIDES = ('left', 'right')


class RobotRetargetError(ValueError):
    """Base of the robot retargeting errors (bad mapping, robot model, input)."""


class MappingError(RobotRetargetError):
    """A mapping file that cannot be used; the message names the file and the key."""


class RobotModelError(RobotRetargetError):
    """A robot model that cannot be loaded (missing file, MJCF that does not compile)."""


class MissingBodiesError(RobotModelError):
    """The robot model lacks bodies that the mapping names.

    ``missing`` lists them; ``model`` is the model file. Fix the mapping's ``frames`` /
    ``arms`` entries (or give the matching mapping with the model)."""

    def __init__(self, model: str, mapping: str, missing: list[str], available: list[str]):
        self.model, self.mapping, self.missing = model, mapping, list(missing)
        shown = ', '.join(available[:40]) + (' ...' if len(available) > 40 else '')
        super().__init__(f'robot model {model} has no bodies named {", ".join(missing)} '
                         f'(needed by mapping {mapping}); its bodies are: {shown}')


@dataclass(frozen=True)
class FrameMap:
    """One role of the mapping."""

    body: str                              #: robot body
    offset: tuple = (0.0, 0.0, 0.0)        #: point in the body frame (m) that the role's position means
    position_cost: float = 0.0             #: weight of the position task (1 / m)
    orientation_cost: float = 0.0          #: weight of the orientation task (1 / rad)


@dataclass(frozen=True)
class RobotMapping:
    """A parsed mapping file."""

    name: str
    source: str                            #: the YAML file it came from
    model: str                             #: robot MJCF, relative to the data folder or absolute
    frames: dict = field(default_factory=dict)        #: role -> FrameMap
    arms: dict = field(default_factory=dict)          #: side -> (shoulder body, elbow body)
    rest_pose: dict = field(default_factory=dict)     #: joint -> angle (rad)
    posture_cost: float = 0.05
    velocity_default: float = 10.0                    #: rad/s for joints not listed
    velocity_limits: dict = field(default_factory=dict)   #: joint -> rad/s
    remove_bodies: tuple = ()

    def bodies(self) -> list[str]:
        """Every robot body the mapping names."""
        names = [f.body for f in self.frames.values()]
        for shoulder, elbow in self.arms.values():
            names += [shoulder, elbow]
        return list(dict.fromkeys(names))


def _number(value, where: str) -> float:
    try:
        out = float(value)
    except (TypeError, ValueError):
        raise MappingError(f'{where}: expected a number, got {value!r}') from None
    if not np.isfinite(out):
        raise MappingError(f'{where}: expected a finite number, got {value!r}')
    return out


def _vec3(value, where: str) -> tuple:
    if not isinstance(value, (list, tuple)) or len(value) != 3:
        raise MappingError(f'{where}: expected [x, y, z], got {value!r}')
    return tuple(_number(v, where) for v in value)


def mapping_path(robot: str) -> Path:
    """The YAML file of a shipped robot name (``g1``, ``h1``) or a path to a mapping file."""
    if robot in SHIPPED:
        return CONFIG_DIR / f'{robot}.yaml'
    path = Path(robot)
    if path.suffix in ('.yaml', '.yml'):
        if not path.is_file():
            raise MappingError(f'{path}: mapping file not found')
        return path
    raise MappingError(f'unknown robot {robot!r}: give one of {", ".join(SHIPPED)} or a mapping .yaml file')


def load_mapping(robot: str) -> RobotMapping:
    """Parse and check a mapping (shipped name or YAML path); raises :class:`MappingError`."""
    import yaml
    path = mapping_path(robot)
    try:
        raw = yaml.safe_load(path.read_text())
    except yaml.YAMLError as err:
        raise MappingError(f'{path}: not valid YAML: {err}') from None
    if not isinstance(raw, dict):
        raise MappingError(f'{path}: expected a mapping at the top level')
    known = {'name', 'model', 'frames', 'arms', 'rest_pose', 'posture_cost', 'velocity_limits',
             'remove_bodies'}
    unknown = sorted(set(raw) - known)
    if unknown:
        raise MappingError(f'{path}: unknown keys {", ".join(unknown)} (known: {", ".join(sorted(known))})')
    for key in ('model', 'frames', 'arms'):
        if key not in raw:
            raise MappingError(f'{path}: missing key {key!r}')
    frames = {}
    raw_frames = raw['frames'] or {}
    bad = sorted(set(raw_frames) - set(ROLES))
    if bad:
        raise MappingError(f'{path}: frames: unknown roles {", ".join(bad)} (roles: {", ".join(ROLES)})')
    missing = [r for r in REQUIRED_ROLES if r not in raw_frames]
    if missing:
        raise MappingError(f'{path}: frames: missing roles {", ".join(missing)}')
    for role, spec in raw_frames.items():
        where = f'{path}: frames.{role}'
        if not isinstance(spec, dict) or 'body' not in spec:
            raise MappingError(f'{where}: expected {{body: <robot body>, ...}}')
        extra = sorted(set(spec) - {'body', 'offset', 'position_cost', 'orientation_cost'})
        if extra:
            raise MappingError(f'{where}: unknown keys {", ".join(extra)}')
        frames[role] = FrameMap(str(spec['body']), _vec3(spec.get('offset', [0, 0, 0]), f'{where}.offset'),
                                _number(spec.get('position_cost', 0.0), f'{where}.position_cost'),
                                _number(spec.get('orientation_cost', 0.0), f'{where}.orientation_cost'))
    arms = {}
    for side in SIDES:
        spec = (raw['arms'] or {}).get(side)
        if not isinstance(spec, dict) or not {'shoulder', 'elbow'} <= set(spec):
            raise MappingError(f'{path}: arms.{side}: expected {{shoulder: <body>, elbow: <body>}}')
        arms[side] = (str(spec['shoulder']), str(spec['elbow']))
    vel = dict(raw.get('velocity_limits') or {})
    default = _number(vel.pop('default', 10.0), f'{path}: velocity_limits.default')
    vel = {str(k): _number(v, f'{path}: velocity_limits.{k}') for k, v in vel.items()}
    if default <= 0 or any(v <= 0 for v in vel.values()):
        raise MappingError(f'{path}: velocity_limits must be positive')
    return RobotMapping(
        name=str(raw.get('name', path.stem)), source=str(path), model=str(raw['model']), frames=frames, arms=arms,
        rest_pose={str(k): _number(v, f'{path}: rest_pose.{k}') for k, v in (raw.get('rest_pose') or {}).items()},
        posture_cost=_number(raw.get('posture_cost', 0.05), f'{path}: posture_cost'),
        velocity_default=default, velocity_limits=vel,
        remove_bodies=tuple(str(b) for b in (raw.get('remove_bodies') or ())))


def resolve_model_path(mapping: RobotMapping, model: str | Path | None = None,
                       data_dir: str | Path | None = None) -> Path:
    """The robot MJCF to load: ``model`` when given, else the mapping's, relative to ``data_dir``
    (default: the data folder of :mod:`physguide_physics.datadir`)."""
    if model:
        path = Path(model)
    else:
        path = Path(mapping.model)
        if not path.is_absolute():
            if data_dir is None:
                from ..datadir import default_data_dir
                data_dir = default_data_dir()
            if data_dir is None:
                raise RobotModelError(
                    f'robot {mapping.name}: the model {mapping.model} is relative to the data folder and there is '
                    f'none (set PHYSGUIDE_DATA, or give the robot model path)')
            path = Path(data_dir) / path
    if not path.is_file():
        raise RobotModelError(f'robot model {path} not found')
    return path


def load_robot_spec(mapping: RobotMapping, path: str | Path | None = None, xml: str | None = None):
    """Read and compile the robot MJCF (a file, or ``xml`` text) with the mapping's checks applied.

    Removes ``remove_bodies``; raises :class:`MissingBodiesError` when a body the mapping names
    is absent, :class:`RobotModelError` when the model does not compile or has no free joint at
    the pelvis body. Returns (MjSpec, MjModel); sites may be added to the spec and it recompiled.
    """
    import mujoco
    label = str(path) if path is not None else '<inline MJCF>'
    try:
        spec = mujoco.MjSpec.from_string(xml) if xml is not None else mujoco.MjSpec.from_file(str(path))
    except Exception as err:  # noqa: BLE001 - mujoco raises ValueError or its own errors
        raise RobotModelError(f'robot model {label}: cannot be read: {err}') from None
    names = [b.name for b in spec.bodies]
    missing = [b for b in [*mapping.bodies(), *mapping.remove_bodies] if b not in names]
    if missing:
        raise MissingBodiesError(label, mapping.source, missing, [n for n in names if n and n != 'world'])
    for name in mapping.remove_bodies:
        spec.delete(spec.body(name))
    try:
        model = spec.compile()
    except Exception as err:  # noqa: BLE001
        raise RobotModelError(f'robot model {label}: does not compile: {err}') from None
    base = model.body(mapping.frames['pelvis'].body)
    jnt = model.body_jntadr[base.id]
    if model.body_jntnum[base.id] < 1 or model.jnt_type[jnt] != mujoco.mjtJoint.mjJNT_FREE:
        raise RobotModelError(f'robot model {label}: the pelvis body {base.name!r} needs a free joint '
                              f'(a floating base)')
    hinge_types = (int(mujoco.mjtJoint.mjJNT_HINGE), int(mujoco.mjtJoint.mjJNT_SLIDE))
    others = [model.joint(j).name for j in range(model.njnt)
              if j != jnt and int(model.jnt_type[j]) not in hinge_types]
    if others:
        raise RobotModelError(f'robot model {label}: only hinge and slide joints besides the floating base '
                              f'are supported; found {", ".join(others)}')
    return spec, model
