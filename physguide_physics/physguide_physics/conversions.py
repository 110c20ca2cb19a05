"""Conversions between physguide_msgs / sensor_msgs messages and tracker arrays (no rclpy)."""

from __future__ import annotations

from array import array

import numpy as np

from .humanoid import PARENTS_OF_SITES


def stamp_ns(stamp) -> int:
    return int(stamp.sec) * 1_000_000_000 + int(stamp.nanosec)


def reference_from_request(req, qpos_names: list[str]) -> tuple[np.ndarray | None, np.ndarray | None, str]:
    """A TrackMotion request's references in the tracker's qpos order: (N, nq) ``reference_qpos``,
    (N, nq) ``fallback_qpos`` (None when it has none) and ''; or (None, None, why)."""
    n = len(req.frame_stamps)
    names = list(req.qpos_names)
    if n == 0:
        return None, None, 'frame_stamps is empty'
    missing = sorted(set(qpos_names) - set(names))
    if missing:
        return None, None, f'qpos_names lacks {len(missing)} of the humanoid\'s coordinates: {", ".join(missing[:6])}'
    if len(set(names)) != len(names):
        return None, None, 'qpos_names has duplicates'
    values = np.asarray(req.reference_qpos, dtype=np.float64)
    if values.size != n * len(names):
        return None, None, (f'reference_qpos has {values.size} values, expected frames x names = '
                            f'{n} x {len(names)} = {n * len(names)}')
    stamps = [stamp_ns(s) for s in req.frame_stamps]
    if any(b <= a for a, b in zip(stamps, stamps[1:])):
        return None, None, 'frame_stamps must be strictly increasing'
    if req.commit_frames > n:
        return None, None, f'commit_frames {req.commit_frames} exceeds the {n} frames sent'
    sim = int(req.simulate_frames)
    if sim and not max(1, req.commit_frames) <= sim <= n:
        return None, None, f'simulate_frames {sim} is outside commit_frames..frames sent ({req.commit_frames}..{n})'
    fallback = np.asarray(getattr(req, 'fallback_qpos', ()), dtype=np.float64)
    if fallback.size not in (0, values.size):
        return None, None, (f'fallback_qpos has {fallback.size} values, expected none or reference_qpos\'s '
                            f'{values.size}')
    order = [names.index(q) for q in qpos_names]
    ordered = lambda v: v.reshape(n, len(names))[:, order]  # noqa: E731
    return ordered(values), (ordered(fallback) if fallback.size else None), ''


def doubles(values) -> array:
    """float64 values as an array.array('d'): a message's float64[] field takes it without the
    per-element checks a list goes through."""
    out = array('d')
    out.frombytes(np.ascontiguousarray(values, dtype=np.float64).tobytes())
    return out


def contact_array(header, contacts) -> object:
    """A physguide_msgs/ContactArray from the tracker's ContactInfo list."""
    from physguide_msgs.msg import Contact, ContactArray
    msg = ContactArray()
    msg.header = header
    for c in contacts:
        m = Contact()
        m.body_name = c.body
        m.in_contact = bool(c.in_contact)
        m.normal_force = float(c.normal_force)
        m.point.x, m.point.y, m.point.z = (float(v) for v in c.point)
        m.normal.x, m.normal.y, m.normal.z = (float(v) for v in c.normal)
        msg.contacts.append(m)
    return msg


def joint_state(header, names, position, velocity) -> object:
    from sensor_msgs.msg import JointState
    msg = JointState()
    msg.header = header
    msg.name = list(names)
    msg.position = doubles(position)
    msg.velocity = doubles(velocity)
    return msg


def root_pose(header, qpos) -> object:
    """geometry_msgs/PoseStamped of a free-floating base: qpos[:7] = x y z qw qx qy qz."""
    from geometry_msgs.msg import PoseStamped
    msg = PoseStamped()
    msg.header = header
    p, o = msg.pose.position, msg.pose.orientation
    p.x, p.y, p.z = (float(v) for v in qpos[:3])
    o.w, o.x, o.y, o.z = (float(v) for v in qpos[3:7])
    return msg


def pose_to_qpos(pose) -> np.ndarray:
    """(7,) x y z qw qx qy qz of a geometry_msgs/Pose."""
    p, o = pose.position, pose.orientation
    return np.array([p.x, p.y, p.z, o.w, o.x, o.y, o.z], dtype=np.float64)


FOOT_BODIES = (('left_ankle', 'left_foot'), ('right_ankle', 'right_foot'))


def foot_contacts(msg) -> np.ndarray:
    """(2,) bool: left and right foot (ankle or toe body) in contact, from a ContactArray."""
    touching = {c.body_name for c in msg.contacts if c.in_contact}
    return np.array([any(b in touching for b in side) for side in FOOT_BODIES])


def skeleton_markers(header, joints: np.ndarray, contacts, ns: str = 'physguide') -> object:
    """MarkerArray: the simulated skeleton as lines and the contacts as spheres sized by force."""
    from geometry_msgs.msg import Point
    from visualization_msgs.msg import Marker, MarkerArray
    arr = MarkerArray()
    lines = Marker()
    lines.header = header
    lines.ns, lines.id, lines.type, lines.action = ns, 0, Marker.LINE_LIST, Marker.ADD
    lines.scale.x = 0.02
    lines.color.r, lines.color.g, lines.color.b, lines.color.a = 0.2, 0.6, 0.3, 1.0
    lines.pose.orientation.w = 1.0
    for j, p in PARENTS_OF_SITES:
        for idx in (p, j):
            q = joints[idx]
            lines.points.append(Point(x=float(q[0]), y=float(q[1]), z=float(q[2])))
    arr.markers.append(lines)
    for k, c in enumerate(contacts):
        s = Marker()
        s.header = header
        s.ns, s.id, s.type = ns + '/contacts', k + 1, Marker.SPHERE
        s.action = Marker.ADD if c.in_contact else Marker.DELETE
        s.pose.orientation.w = 1.0
        s.pose.position.x, s.pose.position.y, s.pose.position.z = (float(v) for v in c.point)
        size = 0.03 + min(c.normal_force, 1500.0) / 1500.0 * 0.07
        s.scale.x = s.scale.y = s.scale.z = size
        s.color.r, s.color.a = 0.9, 0.8
        arr.markers.append(s)
    return arr

