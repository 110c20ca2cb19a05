"""FBX reader (ASCII and binary, any version ufbx reads) for skeletal animation; ROS-free.

Parsing is ufbx's (https://github.com/ufbx/ufbx, through its Python bindings); this module only
turns a scene into a :class:`~.clip.MocapClip`:

* joints are the scene's skeleton nodes (FBX ``LimbNode``/``Limb``; nodes with a bone
  attribute), each parented to its nearest skeleton ancestor;
* the take is the animation stack with the longest time span (or the one named by ``take``);
  frame rate and length come from the file (the scene's frame rate, the take's start and stop);
* every frame, each node's local transform is evaluated by ufbx (pre/post rotations, pivots and
  rotation order included) and composed down the node tree, so armature and root transforms
  above the skeleton are applied;
* a leaf bone with a ``LimbLength`` (as exporters write it for the bone's own length) gets an
  end site ``<name>_end`` that far along the rig's bone axis (the axis along which the rig's
  children sit from their parents; +X for the Huge FBX Mocap Library conversions of CMU).

Positions are in the file's units and axes, like the other readers; :mod:`.rigs` maps names,
units and the up axis. The scene's unit (``UnitScaleFactor``) is not trusted for the length
unit: converters often leave it at 1 cm whatever they wrote, so the unit is inferred from the
body's height as for BVH.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from .clip import MocapClip, MocapError
from .files import logical_stem, read_bytes


def _ufbx():
    try:
        import ufbx
    except ImportError:
        raise MocapError('reading FBX needs the ufbx package (pip install ufbx==0.0.5, in '
                         'requirements/pip-mode.txt)') from None
    return ufbx


def _matrices(trs) -> np.ndarray:
    """(N, 4, 4) matrices of ufbx Transforms (translation, rotation quaternion x y z w, scale)."""
    t = np.array([tr.translation for tr in trs], dtype=np.float64).reshape(-1, 3)
    q = np.array([tr.rotation for tr in trs], dtype=np.float64).reshape(-1, 4)
    sc = np.array([tr.scale for tr in trs], dtype=np.float64).reshape(-1, 3)
    x, y, z, w = q.T
    rot = np.stack([1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w),
                    2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w),
                    2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)], -1).reshape(-1, 3, 3)
    m = np.zeros((len(t), 4, 4))
    m[:, :3, :3] = rot * sc[:, None, :]
    m[:, :3, 3] = t
    m[:, 3, 3] = 1.0
    return m


def _limb_length(node) -> float:
    """The bone's own length where the exporter wrote one (``LimbLength``), else 0."""
    for props in (node.bone.props, node.props):
        length = float(props.find_real('LimbLength', 0.0))
        if length > 0 and np.isfinite(length):
            return length
    return 0.0


def read_fbx(path: str | Path, take: str | None = None) -> MocapClip:
    """Read the skeletal animation of an FBX file; :class:`MocapError` names the file and why."""
    ufbx = _ufbx()
    path = Path(path)
    data = read_bytes(path)
    try:
        scene = ufbx.load_memory(data)
    except ufbx.UfbxError as err:
        raise MocapError(f'{path}: not a readable FBX file: {err}') from None
    stacks = list(scene.anim_stacks)
    if take is not None:
        stacks = [s for s in stacks if s.name == take]
        if not stacks:
            names = ', '.join(s.name for s in scene.anim_stacks) or 'none'
            raise MocapError(f'{path}: no take named {take!r} (takes: {names})')
    if not stacks:
        raise MocapError(f'{path}: no animation take (an FBX without motion)')
    stack = max(stacks, key=lambda s: s.time_end - s.time_begin)
    fps = float(scene.settings.frames_per_second)
    if not np.isfinite(fps) or fps <= 0:
        raise MocapError(f'{path}: the file gives no frame rate ({fps})')
    span = float(stack.time_end - stack.time_begin)
    if not np.isfinite(span) or span < 0:
        raise MocapError(f'{path}: take {stack.name!r} has an invalid time span')
    n_frames = int(round(span * fps)) + 1
    if span <= 0:
        raise MocapError(f'{path}: take {stack.name!r} has no frames (zero length)')

    # (only node.bone, never node.attrib_type: the bindings crash on some attribute types)
    nodes = list(scene.nodes)
    index = {nodes[i].element_id: i for i in range(len(nodes))}
    parent = [index.get(n.parent.element_id, -1) if n.parent is not None else -1 for n in nodes]
    depth = [n.node_depth for n in nodes]
    bones = sorted((i for i in range(len(nodes)) if nodes[i].bone is not None), key=lambda i: depth[i])
    if not bones:
        raise MocapError(f'{path}: no skeleton (no LimbNode/bone nodes) in the file')
    needed = set()                                    # bones and the nodes above them
    for i in bones:
        while i >= 0 and i not in needed:
            needed.add(i)
            i = parent[i]
    order = sorted(needed, key=lambda i: depth[i])
    bone_set = set(bones)

    def bone_parent(i):
        p = parent[i]
        while p >= 0 and p not in bone_set:
            p = parent[p]
        return p

    names = [nodes[i].name for i in bones]
    if len(set(names)) != len(names):
        dup = sorted({n for n in names if names.count(n) > 1})
        raise MocapError(f'{path}: several skeleton nodes share the names {", ".join(dup)}')
    col = {i: k for k, i in enumerate(bones)}
    parents = [col.get(bone_parent(i), -1) for i in bones]

    # end sites of leaf bones along the rig's bone axis
    has_child = {parents[k] for k in range(len(bones)) if parents[k] >= 0}
    axis = _bone_axis([np.asarray(nodes[i].local_transform.translation) for i, p in zip(bones, parents) if p >= 0])
    ends = []
    for k, i in enumerate(bones):
        length = _limb_length(nodes[i]) if k not in has_child else 0.0
        if length > 0:
            ends.append((k, axis * length))

    times = np.minimum(stack.time_begin + np.arange(n_frames) / fps, stack.time_end)
    anim = stack.anim
    world = {}                                        # node -> (F, 4, 4)
    for i in order:                                   # parents before children
        local = _matrices([ufbx.evaluate_transform(anim, nodes[i], float(t)) for t in times])
        world[i] = local if parent[i] < 0 else world[parent[i]] @ local
    pos = np.empty((n_frames, len(bones) + len(ends), 3))
    for k, i in enumerate(bones):
        pos[:, k] = world[i][:, :3, 3]
    for e, (k, off) in enumerate(ends):
        pos[:, len(bones) + e] = (world[bones[k]] @ np.append(off, 1.0))[:, :3]
    rest_world = {}
    for i in order:
        local = _matrices([nodes[i].local_transform])[0]
        rest_world[i] = local if parent[i] < 0 else rest_world[parent[i]] @ local
    rest = np.array([rest_world[i][:3, 3] for i in bones]
                    + [(rest_world[bones[k]] @ np.append(off, 1.0))[:3] for k, off in ends]).reshape(-1, 3)
    if not np.all(np.isfinite(pos)):
        raise MocapError(f'{path}: NaN or infinite transforms in take {stack.name!r}')
    all_names = names + [f'{names[k]}_end' for k, _ in ends]
    all_parents = parents + [k for k, _ in ends]
    return MocapClip(logical_stem(path), str(path), all_names, all_parents, pos, fps, rest)


def _bone_axis(translations: list[np.ndarray]) -> np.ndarray:
    """Unit vector (+-x, +-y or +-z) along which children sit from their parents in this rig."""
    if not translations:
        return np.array([1.0, 0.0, 0.0])
    t = np.asarray(translations)
    norm = np.linalg.norm(t, axis=1, keepdims=True)
    t = t[norm[:, 0] > 0] / norm[norm[:, 0] > 0]
    if len(t) == 0:
        return np.array([1.0, 0.0, 0.0])
    score = np.concatenate([t.clip(min=0).sum(0), (-t).clip(min=0).sum(0)])
    k = int(np.argmax(score))
    out = np.zeros(3)
    out[k % 3] = 1.0 if k < 3 else -1.0
    return out
