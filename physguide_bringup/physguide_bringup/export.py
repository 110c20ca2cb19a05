"""``physguide export``: a recorded run as BVH (the simulated human) and CSV (the robot).

A recorded run is a bag with the physics_tracker's outputs: ``/joint_states`` (hinge angles),
``/root_pose`` (the pelvis in the world) and ``/contacts``; and, when the robot_retargeter ran,
``/robot/joint_states`` and ``/robot/root_pose``. Messages are decoded with rosbags (no ROS needed).
"""

from __future__ import annotations

import csv
from pathlib import Path

import numpy as np

from physguide_physics.conversions import FOOT_BODIES

from .bagio import BagWriter, bag_summary, decode_messages, typestore


class ExportError(RuntimeError):
    """A bag or option that cannot be exported; the message says what to do."""


def _stamp_ns(header) -> int:
    return int(header.stamp.sec) * 1_000_000_000 + int(header.stamp.nanosec)


def _pose7(pose) -> np.ndarray:
    p, o = pose.position, pose.orientation
    return np.array([p.x, p.y, p.z, o.w, o.x, o.y, o.z], dtype=np.float64)


def read_run(bag: str | Path, prefix: str = '') -> dict:
    """{'stamps': (F,) ns, 'names': [...], 'positions': (F, n), 'root': (F, 7) or None,
    'contacts': (F, 2) bool or None} of ``<prefix>joint_states`` (+ root_pose, contacts) in a bag."""
    topics = {f'/{prefix}joint_states': 'joints', f'/{prefix}root_pose': 'root', f'/{prefix}contacts': 'contacts'}
    got = {'joints': {}, 'root': {}, 'contacts': {}}
    present = {t.name for t in bag_summary(bag).topics}
    if f'/{prefix}joint_states' not in present:
        raise ExportError(f'{bag}: no /{prefix}joint_states topic (topics: {", ".join(sorted(present))})')
    for m, msg in decode_messages(bag, [t for t in topics if t in present]):
        kind = topics[m.topic]
        ns = _stamp_ns(msg.header)
        if kind == 'joints':
            got['joints'][ns] = (list(msg.name), np.asarray(msg.position, dtype=np.float64))
        elif kind == 'root':
            got['root'][ns] = _pose7(msg.pose)
        else:
            touching = {c.body_name for c in msg.contacts if c.in_contact}
            got['contacts'][ns] = np.array([any(b in touching for b in side) for side in FOOT_BODIES])
    if not got['joints']:
        raise ExportError(f'{bag}: no /{prefix}joint_states messages')
    stamps = sorted(got['joints'])
    names = got['joints'][stamps[0]][0]
    positions = []
    for s in stamps:
        n, p = got['joints'][s]
        if n != names:
            order = {k: i for i, k in enumerate(n)}
            missing = [k for k in names if k not in order]
            if missing:
                raise ExportError(f'{bag}: /{prefix}joint_states changes its joint names (lacks {missing[:3]})')
            p = p[[order[k] for k in names]]
        positions.append(p)
    root = (np.array([got['root'][s] for s in stamps])
            if got['root'] and all(s in got['root'] for s in stamps) else None)
    contacts = (np.array([got['contacts'][s] for s in stamps])
                if got['contacts'] and all(s in got['contacts'] for s in stamps) else None)
    return {'stamps': np.array(stamps, dtype=np.int64), 'names': names, 'positions': np.array(positions),
            'root': root, 'contacts': contacts}


def human_qpos(run: dict, humanoid) -> np.ndarray:
    """(F, nq) humanoid qpos of a run (rest root where the bag has no root_pose)."""
    index = {n: i for i, n in enumerate(run['names'])}
    missing = [h for h in humanoid.hinges if h not in index]
    if missing:
        raise ExportError(f'joint_states lacks {len(missing)} of the humanoid\'s joints ({", ".join(missing[:4])}); '
                          f'is it the physics_tracker\'s output, and the right --body?')
    n = len(run['stamps'])
    q = np.tile(humanoid.rest_qpos(), (n, 1))
    q[:, 7:] = run['positions'][:, [index[h] for h in humanoid.hinges]]
    if run['root'] is not None:
        q[:, :7] = run['root']
    return q


def fps_of(stamps: np.ndarray, default: float = 30.0) -> float:
    if len(stamps) < 2:
        return default
    return float(1e9 / np.median(np.diff(stamps)))


def write_robot_csv(path: str | Path, stamps: np.ndarray, names, joints: np.ndarray,
                    base: np.ndarray | None = None) -> Path:
    """CSV: ``time`` (s from the first frame), ``stamp_ns``, the base pose when known
    (``root_x .. root_qz``), then one column per joint (rad)."""
    path = Path(path)
    with path.open('w', newline='') as f:
        w = csv.writer(f)
        root_cols = ['root_x', 'root_y', 'root_z', 'root_qw', 'root_qx', 'root_qy', 'root_qz'] if base is not None else []
        w.writerow(['time', 'stamp_ns', *root_cols, *names])
        for k, s in enumerate(stamps):
            row = [f'{(s - stamps[0]) * 1e-9:.6f}', int(s)]
            if base is not None:
                row += [f'{v:.6f}' for v in base[k]]
            w.writerow(row + [f'{v:.6f}' for v in joints[k]])
    return path


def recorded_body(bag: str | Path):
    """The body a recorded run was made with (the tracker's latched ``/body``), or None."""
    from physguide_physics.body import body_from_dict
    import json
    if '/body' not in {t.name for t in bag_summary(bag).topics}:
        return None
    for _, msg in decode_messages(bag, ['/body']):
        text = msg.data
        try:
            return body_from_dict(json.loads(text), f'{bag}: /body')
        except ValueError as err:
            raise ExportError(f'{bag}: /body is not a body: {err}') from None
    return None


def choose_body(bag: str | Path, body: str | Path | None = None, height: float | None = None):
    """The body to export a run with: the run's own (``/body`` in the bag) unless the user gives
    one (``body`` JSON or a standard body of ``height``); a given body that differs from the run's
    by more than 5 mm is refused, and a bag without ``/body`` needs one given."""
    from physguide_physics.body import body_difference, body_from_json, describe
    from physguide_physics.humanoid import BodyDims
    rec = recorded_body(bag)
    given = body_from_json(body) if body else (BodyDims.standard(float(height)) if height is not None else None)
    if rec is not None and given is not None and body_difference(rec, given) > 0.005:
        what = f'--body {body}' if body else f'--height {height:g}'
        raise ExportError(f'{bag} was recorded with a {describe(rec)} body, but {what} is a {describe(given)} '
                          'body: leave it out to use the run\'s body, or give the body the run used')
    if rec is None and given is None:
        raise ExportError(f'{bag} does not carry the body of the run (no /body topic: recorded without it): '
                          'give --body bodies/<id>.json or --height of the standard body the run used')
    return rec if rec is not None else given


def export_run(bag: str | Path, humanoid, bvh: str | Path | None = None, robot_csv: str | Path | None = None,
               robot: str = 'g1', model: str | None = None, retarget: bool = False) -> list[str]:
    """Write the BVH and / or robot CSV of a recorded run; returns lines to print."""
    from physguide_physics.mocap.bvh import write_bvh
    lines = []
    for target in (bvh, robot_csv):           # before any work: a bad folder fails at once
        if target:
            Path(target).parent.mkdir(parents=True, exist_ok=True)
    run = read_run(bag)
    q = human_qpos(run, humanoid)
    fps = fps_of(run['stamps'])
    if run['root'] is None:
        lines.append(f'note: {bag} has no /root_pose for every frame: the pelvis stays at the origin')
    if bvh:
        write_bvh(bvh, humanoid, q, fps)
        lines.append(f'bvh: {bvh} ({len(q)} frames at {fps:.3g} fps, simulated human)')
    if robot_csv:
        recorded = None
        if not retarget:
            try:
                recorded = read_run(bag, prefix='robot/')
            except ExportError:
                recorded = None
        if recorded is not None:
            write_robot_csv(robot_csv, recorded['stamps'], recorded['names'], recorded['positions'], recorded['root'])
            lines.append(f'robot csv: {robot_csv} ({len(recorded["stamps"])} frames of /robot/joint_states as recorded)')
        else:
            from physguide_physics.robot.retarget import RetargetConfig, RobotRetargeter
            rt = RobotRetargeter(robot, humanoid, model=model, config=RetargetConfig(fps=fps))
            res = rt.retarget_clip(q, run['contacts'])
            write_robot_csv(robot_csv, run['stamps'], rt.joint_names, res.joints, res.qpos[:, :7])
            lines.append(f'robot csv: {robot_csv} ({len(q)} frames retargeted onto {rt.mapping.name}, '
                         f'{len(rt.joint_names)} joints)')
    return lines


def write_run_bag(qpos: np.ndarray, humanoid, out: str | Path, fps: float = 30.0, contacts: np.ndarray | None = None,
                  storage: str = 'mcap', start_s: int = 1_700_000_000) -> int:
    """A bag shaped like a recorded physics_tracker run (joint_states, root_pose, contacts) from
    (F, nq) humanoid qpos and (F, 2) foot contact flags; returns the number of frames."""
    store = typestore()
    T = store.types
    Header, Time = T['std_msgs/msg/Header'], T['builtin_interfaces/msg/Time']
    Point, Pose, Quaternion = T['geometry_msgs/msg/Point'], T['geometry_msgs/msg/Pose'], T['geometry_msgs/msg/Quaternion']
    Vector3 = T['geometry_msgs/msg/Vector3']
    from physguide_physics.body import body_to_json
    topics = {'/joint_states': 'sensor_msgs/msg/JointState', '/root_pose': 'geometry_msgs/msg/PoseStamped',
              '/contacts': 'physguide_msgs/msg/ContactArray'}
    q = np.asarray(qpos, dtype=np.float64)
    with BagWriter(out, storage) as bag:
        for topic, msgtype in topics.items():
            bag.add_topic(topic, msgtype)
        bag.add_topic('/body', 'std_msgs/msg/String')
        bag.write('/body', start_s * 1_000_000_000 - 1,
                  store.serialize_cdr(T['std_msgs/msg/String'](data=body_to_json(humanoid.dims)), 'std_msgs/msg/String'))
        for f in range(len(q)):
            t_ns = start_s * 1_000_000_000 + int(round(f * 1e9 / fps))
            header = Header(stamp=Time(sec=t_ns // 1_000_000_000, nanosec=t_ns % 1_000_000_000), frame_id='world')
            vel = (q[f, 7:] - q[max(f - 1, 0), 7:]) * fps
            js = T['sensor_msgs/msg/JointState'](header=header, name=list(humanoid.hinges), position=q[f, 7:],
                                                 velocity=vel, effort=np.zeros(0))
            bag.write('/joint_states', t_ns, store.serialize_cdr(js, topics['/joint_states']))
            pose = T['geometry_msgs/msg/PoseStamped'](header=header, pose=Pose(
                position=Point(x=q[f, 0], y=q[f, 1], z=q[f, 2]),
                orientation=Quaternion(w=q[f, 3], x=q[f, 4], y=q[f, 5], z=q[f, 6])))
            bag.write('/root_pose', t_ns, store.serialize_cdr(pose, topics['/root_pose']))
            items = []
            for side, name in enumerate(('left_ankle', 'right_ankle')):
                touching = bool(contacts[f, side]) if contacts is not None else False
                items.append(T['physguide_msgs/msg/Contact'](
                    body_name=name, in_contact=touching, normal_force=400.0 if touching else 0.0,
                    point=Point(x=0.0, y=0.0, z=0.0), normal=Vector3(x=0.0, y=0.0, z=1.0)))
            arr = T['physguide_msgs/msg/ContactArray'](header=header, contacts=items)
            bag.write('/contacts', t_ns, store.serialize_cdr(arr, topics['/contacts']))
    return len(q)
