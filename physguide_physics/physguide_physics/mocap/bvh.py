"""BVH reader (ROS-free): hierarchy with any channel order, offsets, end sites; forward kinematics.

Conventions: rotation channels are intrinsic, applied in the order listed
(the first listed is the outermost); position channels on a joint are added to
its OFFSET (for the usual root-only case with a zero offset this is the same
as taking them as the position). Values are in the file's units and axes;
:mod:`physguide_physics.mocap.rigs` infers units and the up axis.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ..rotations import euler_to_matrix
from .clip import MocapClip, MocapError
from .files import logical_stem, read_text

_CHANNELS = {'xposition', 'yposition', 'zposition', 'xrotation', 'yrotation', 'zrotation'}


def _tokens(text: str):
    for lineno, line in enumerate(text.splitlines(), 1):
        for tok in line.replace('{', ' { ').replace('}', ' } ').split():
            yield lineno, tok


def read_bvh(path: str | Path) -> MocapClip:
    """Read a BVH file; raises :class:`MocapError` naming the file, line and problem."""
    path = Path(path)
    text = read_text(path)
    head, sep, motion = text.partition('MOTION')
    if not sep:
        raise MocapError(f'{path}: no MOTION section (truncated or not a BVH file)')
    if 'HIERARCHY' not in head:
        raise MocapError(f'{path}: no HIERARCHY section (not a BVH file)')

    names, parents, offsets, channels = [], [], [], []
    end_sites = []             # (parent index, offset)
    toks = list(_tokens(head[head.index('HIERARCHY') + len('HIERARCHY'):]))
    pos = 0

    def expect_floats(n, what):
        nonlocal pos
        try:
            vals = [float(toks[pos + k][1]) for k in range(n)]
        except (IndexError, ValueError):
            line = toks[min(pos, len(toks) - 1)][0] if toks else 0
            raise MocapError(f'{path}: line {line}: expected {n} numbers for {what}') from None
        pos += n
        return vals

    stack = []
    while pos < len(toks):
        line, tok = toks[pos]
        pos += 1
        if tok in ('ROOT', 'JOINT'):
            if pos >= len(toks):
                raise MocapError(f'{path}: line {line}: joint without a name')
            names.append(toks[pos][1])
            pos += 1
            parents.append(stack[-1] if stack else -1)
            offsets.append(None)
            channels.append([])
            stack.append(len(names) - 1)
            if tok == 'ROOT' and len(stack) != 1:
                raise MocapError(f'{path}: line {line}: ROOT inside another joint')
        elif tok == 'End':
            pos += 1          # 'Site'
            if pos + 1 >= len(toks) or toks[pos][1] != '{' or toks[pos + 1][1] != 'OFFSET':
                raise MocapError(f'{path}: line {line}: malformed End Site')
            pos += 2
            end_sites.append((stack[-1], expect_floats(3, 'End Site OFFSET')))
            if pos >= len(toks) or toks[pos][1] != '}':
                raise MocapError(f'{path}: line {line}: End Site not closed')
            pos += 1
        elif tok == 'OFFSET':
            if not stack:
                raise MocapError(f'{path}: line {line}: OFFSET outside a joint')
            offsets[stack[-1]] = expect_floats(3, f'OFFSET of {names[stack[-1]]}')
        elif tok == 'CHANNELS':
            n = int(expect_floats(1, 'CHANNELS count')[0])
            chans = [t for _, t in toks[pos:pos + n]]
            if len(chans) != n or any(c.lower() not in _CHANNELS for c in chans):
                raise MocapError(f'{path}: line {line}: CHANNELS {n} followed by {chans}')
            pos += n
            channels[stack[-1]] = [c.lower() for c in chans]
        elif tok == '{':
            continue
        elif tok == '}':
            if not stack:
                raise MocapError(f'{path}: line {line}: unbalanced braces')
            stack.pop()
        else:
            raise MocapError(f'{path}: line {line}: unexpected {tok!r} in HIERARCHY')
    if stack:
        raise MocapError(f'{path}: HIERARCHY has unclosed joints ({names[stack[-1]]})')
    if not names:
        raise MocapError(f'{path}: HIERARCHY has no joints')
    missing = [n for n, o in zip(names, offsets) if o is None]
    if missing:
        raise MocapError(f'{path}: joints without OFFSET: {", ".join(missing)}')
    bad_offsets = [n for n, o in zip(names, offsets) if not np.all(np.isfinite(o))]
    bad_offsets += [f'End Site of {names[p]}' for p, o in end_sites if not np.all(np.isfinite(o))]
    if bad_offsets:
        raise MocapError(f'{path}: NaN or infinite OFFSET of {", ".join(bad_offsets)}')

    # --- MOTION ---
    lines = motion.splitlines()
    body = [ln for ln in lines if ln.strip()]
    try:
        n_frames = int(body[0].split(':')[1])
        frame_time = float(body[1].split(':')[1])
    except (IndexError, ValueError):
        raise MocapError(f'{path}: MOTION must start with "Frames: N" and "Frame Time: t"') from None
    if n_frames < 1:
        raise MocapError(f'{path}: the MOTION section has no frames (Frames: {n_frames})')
    if not np.isfinite(frame_time) or frame_time <= 0:
        raise MocapError(f'{path}: Frame Time must be positive, got {frame_time}')
    n_chan = sum(len(c) for c in channels)
    rows = body[2:]
    if len(rows) < n_frames:
        raise MocapError(f'{path}: declares {n_frames} frames but has {len(rows)} (file truncated?)')
    data = np.empty((n_frames, n_chan))
    for i, row in enumerate(rows[:n_frames]):
        vals = row.split()
        if len(vals) != n_chan:
            raise MocapError(f'{path}: frame {i}: {len(vals)} values, the hierarchy has {n_chan} channels')
        try:
            data[i] = [float(v) for v in vals]
        except ValueError:
            raise MocapError(f'{path}: frame {i}: a value is not a number') from None
    bad = ~np.isfinite(data)
    if bad.any():
        f, c = np.argwhere(bad)[0]
        raise MocapError(f'{path}: frame {f}: channel {c} is {data[f, c]} (NaN or infinite values)')

    positions, rest = _forward(names, parents, np.asarray(offsets), channels, data, end_sites)
    all_names = names + [f'{names[p]}_end' if sum(1 for q, _ in end_sites if q == p) == 1
                         else f'{names[p]}_end{k}' for k, (p, _) in enumerate(end_sites)]
    all_parents = parents + [p for p, _ in end_sites]
    return MocapClip(logical_stem(path), str(path), all_names, all_parents, positions, 1.0 / frame_time, rest)


def _forward(names, parents, offsets, channels, data, end_sites):
    """Global positions (F, J + E, 3) and the rest pose (J + E, 3)."""
    n_frames, n_joints = data.shape[0], len(names)
    g_rot = np.empty((n_frames, n_joints, 3, 3))
    g_pos = np.empty((n_frames, n_joints, 3))
    rest = np.zeros((n_joints + len(end_sites), 3))
    col = 0
    for j in range(n_joints):
        chans = channels[j]
        vals = data[:, col:col + len(chans)]
        col += len(chans)
        trans = np.broadcast_to(offsets[j], (n_frames, 3)).copy()
        rot_axes, rot_cols = [], []
        for k, c in enumerate(chans):
            if c.endswith('position'):
                trans[:, 'xyz'.index(c[0])] += vals[:, k]
            else:
                rot_axes.append(c[0])
                rot_cols.append(k)
        local = (euler_to_matrix(np.deg2rad(vals[:, rot_cols]), ''.join(rot_axes)) if rot_axes
                 else np.broadcast_to(np.eye(3), (n_frames, 3, 3)))
        p = parents[j]
        if p < 0:
            g_rot[:, j] = local
            g_pos[:, j] = trans
            rest[j] = offsets[j]
        else:
            g_rot[:, j] = g_rot[:, p] @ local
            g_pos[:, j] = g_pos[:, p] + np.einsum('fij,fj->fi', g_rot[:, p], trans)
            rest[j] = rest[p] + offsets[j]
    ends = [g_pos[:, p] + np.einsum('fij,j->fi', g_rot[:, p], np.asarray(off)) for p, off in end_sites]
    for k, (p, off) in enumerate(end_sites):
        rest[n_joints + k] = rest[p] + np.asarray(off)
    positions = np.concatenate([g_pos] + [e[:, None] for e in ends], axis=1) if ends else g_pos
    return positions, rest


# --- writing -----------------------------------------------------------------------------------

#: world (x forward, y left, z up) -> BVH axes (x left, y up, z forward): the usual Y-up BVH frame
WORLD_TO_BVH = np.array([[0.0, 1.0, 0.0], [0.0, 0.0, 1.0], [1.0, 0.0, 0.0]])


def matrix_to_zxy(rot: np.ndarray) -> np.ndarray:
    """(..., 3) angles (rad) with ``rot = Rz(a) Rx(b) Ry(c)``: BVH channels ``Zrotation Xrotation
    Yrotation`` (intrinsic, first listed outermost). Near b = +-90 degrees, c takes the twist."""
    r = np.asarray(rot, dtype=np.float64)
    b = np.arcsin(np.clip(r[..., 2, 1], -1.0, 1.0))
    a = np.arctan2(-r[..., 0, 1], r[..., 1, 1])
    c = np.arctan2(-r[..., 2, 0], r[..., 2, 2])
    return np.stack([a, b, c], axis=-1)


def write_bvh(path: str | Path, humanoid, qpos: np.ndarray, fps: float, unit: float = 0.01) -> Path:
    """Write (F, nq) humanoid qpos as a BVH file (Y up, facing +Z, lengths in ``unit`` metres: cm).

    The hierarchy is the humanoid's: one joint per body with its rest offset (the skeleton of
    :mod:`physguide_physics.skeleton`, bodies named as there), end sites for the head top, the
    hands and the toes; the root has position and rotation channels, every other joint
    ``Zrotation Xrotation Yrotation``. :func:`read_bvh` reads it back to the humanoid's joint
    positions (tested)."""
    import mujoco

    from ..humanoid import BODIES, tree_order
    from ..skeleton import JOINTS, PARENTS
    q = np.asarray(qpos, dtype=np.float64)
    model = humanoid.model()
    if q.ndim != 2 or q.shape[1] != model.nq:
        raise MocapError(f'expected qpos (F, {model.nq}), got {q.shape}')
    if not np.all(np.isfinite(q)):
        raise MocapError('qpos has NaN or infinite values')
    dims, scale = humanoid.dims, 1.0 / unit
    order = tree_order()
    ids = [mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, b) for b in order]
    ends = {'head': np.array([0.0, 0.0, 0.13 * dims.height]),
            'left_wrist': dims.offset('left_hand'), 'right_wrist': dims.offset('right_hand'),
            'left_foot': np.array([0.045 * dims.height, 0.0, 0.0]),
            'right_foot': np.array([0.045 * dims.height, 0.0, 0.0])}

    def fmt(v):
        return ' '.join(f'{x:.6f}' for x in WORLD_TO_BVH @ np.asarray(v) * scale)

    lines = ['HIERARCHY']

    def emit(name, depth):
        pad = '  ' * depth
        i = JOINTS.index(name)
        if i == 0:
            lines.extend([f'ROOT {name}', '{', f'  OFFSET {fmt(np.zeros(3))}',
                          '  CHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation Yrotation'])
        else:
            lines.extend([f'{pad}JOINT {name}', f'{pad}{{', f'{pad}  OFFSET {fmt(dims.offset(name))}',
                          f'{pad}  CHANNELS 3 Zrotation Xrotation Yrotation'])
        kids = [JOINTS[c] for c in range(len(JOINTS)) if PARENTS[c] == i and JOINTS[c] in BODIES]
        for k in kids:
            emit(k, depth + 1)
        if name in ends:
            lines.extend([f'{pad}  End Site', f'{pad}  {{', f'{pad}    OFFSET {fmt(ends[name])}', f'{pad}  }}'])
        lines.append(f'{pad}}}')
    emit('pelvis', 0)
    lines += ['MOTION', f'Frames: {len(q)}', f'Frame Time: {1.0 / fps:.8f}']
    data = mujoco.MjData(model)
    parent_of = {b: JOINTS[PARENTS[JOINTS.index(b)]] for b in order[1:]}
    index = {b: k for k, b in enumerate(order)}
    for frame in q:
        data.qpos[:] = frame
        mujoco.mj_kinematics(model, data)
        world = data.xmat[ids].reshape(-1, 3, 3)
        row = [WORLD_TO_BVH @ data.xpos[ids[0]] * scale]
        for k, b in enumerate(order):
            local = world[k] if k == 0 else world[index[parent_of[b]]].T @ world[k]
            row.append(np.rad2deg(matrix_to_zxy(WORLD_TO_BVH @ local @ WORLD_TO_BVH.T)))
        lines.append(' '.join(f'{x:.6f}' for x in np.concatenate(row)))
    path = Path(path)
    path.write_text('\n'.join(lines) + '\n')
    return path
