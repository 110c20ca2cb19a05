"""The canonical body skeleton: a pelvis-rooted 24-joint tree with SMPL-style names (ROS-free).

Joint order and parents follow the SMPL convention so that motion data and
learned models can share one indexing. :func:`forward_positions` turns
per-joint local rotations and bone offsets into joint positions.
"""

from __future__ import annotations

import numpy as np

JOINTS = (
    'pelvis', 'left_hip', 'right_hip', 'spine1', 'left_knee', 'right_knee',
    'spine2', 'left_ankle', 'right_ankle', 'spine3', 'left_foot', 'right_foot',
    'neck', 'left_collar', 'right_collar', 'head', 'left_shoulder', 'right_shoulder',
    'left_elbow', 'right_elbow', 'left_wrist', 'right_wrist', 'left_hand', 'right_hand',
)

#: Parent index of each joint in :data:`JOINTS` (-1 for the root).
PARENTS = (-1, 0, 0, 0, 1, 2, 3, 4, 5, 6, 7, 8, 9, 9, 9, 12, 13, 14, 16, 17, 18, 19, 20, 21)

NUM_JOINTS = len(JOINTS)

#: Indices in :data:`JOINTS` of the joints on the feet: the ankles, then the toes (left, right each).
FEET = tuple(JOINTS.index(j) for j in ('left_ankle', 'right_ankle', 'left_foot', 'right_foot'))


def twin_name(name: str) -> str:
    """The name of a joint's, body's or keypoint's mirror twin: ``left_`` and ``right_`` traded,
    a name of neither side its own twin."""
    if name.startswith('left_'):
        return 'right_' + name[5:]
    if name.startswith('right_'):
        return 'left_' + name[6:]
    return name


class SkeletonError(ValueError):
    """A joint name or array that does not fit the canonical skeleton."""


def joint_index(name: str) -> int:
    """Index of a joint by name; SkeletonError listing the names otherwise."""
    try:
        return JOINTS.index(name)
    except ValueError:
        raise SkeletonError(f'unknown joint {name!r}; joints are: {", ".join(JOINTS)}') from None


def children(index: int) -> tuple[int, ...]:
    """Indices of the joints whose parent is ``index``."""
    return tuple(i for i, p in enumerate(PARENTS) if p == index)


def forward_positions(local_rotations: np.ndarray, offsets: np.ndarray,
                      root_position: np.ndarray) -> np.ndarray:
    """Joint positions from local rotations.

    local_rotations: (J, 3, 3) rotation of each joint relative to its parent
    (the root's is its world orientation); offsets: (J, 3) position of each
    joint in its parent's frame (the root's entry is ignored); root_position: (3,).
    Returns (J, 3) world positions.
    """
    rot = np.asarray(local_rotations, dtype=np.float64)
    off = np.asarray(offsets, dtype=np.float64)
    if rot.shape != (NUM_JOINTS, 3, 3) or off.shape != (NUM_JOINTS, 3):
        raise SkeletonError(f'expected rotations ({NUM_JOINTS}, 3, 3) and offsets ({NUM_JOINTS}, 3), '
                            f'got {rot.shape} and {off.shape}')
    world_rot = np.empty_like(rot)
    pos = np.empty((NUM_JOINTS, 3))
    for j, p in enumerate(PARENTS):       # parents come before children
        if p < 0:
            world_rot[j] = rot[j]
            pos[j] = np.asarray(root_position, dtype=np.float64)
        else:
            world_rot[j] = world_rot[p] @ rot[j]
            pos[j] = pos[p] + world_rot[p] @ off[j]
    return pos


def bone_lengths(positions: np.ndarray) -> np.ndarray:
    """(J,) distance of each joint to its parent (0 for the root), from (..., J, 3) positions
    (averaged over leading axes)."""
    pos = np.asarray(positions, dtype=np.float64)
    if pos.shape[-2:] != (NUM_JOINTS, 3):
        raise SkeletonError(f'expected positions (..., {NUM_JOINTS}, 3), got {pos.shape}')
    parents = np.array([max(p, 0) for p in PARENTS])
    lengths = np.linalg.norm(pos - pos[..., parents, :], axis=-1)
    return lengths.reshape(-1, NUM_JOINTS).mean(axis=0)
