"""Mapping of source rigs onto the canonical 24-joint skeleton; units and up axis (ROS-free).

Each rig is a table from canonical joint to an expression over the rig's joint
names: a name (that joint's position), ``('lerp', a, b, t)`` (a point a
fraction t of the way from a to b, for canonical joints the rig has no joint
for) or a list of alternatives (the first that exists). ``{s}`` stands for the
rig's side token (for example ``Left``/``Right`` or ``l``/``r``). A file is
matched against every rig in :data:`RIGS` in order; the first whose every
expression resolves is used. An unknown rig raises :class:`MocapError` that
lists, for the closest rig, the canonical joints it could not map.

Length units: taken from the file where it states them (ASF), else chosen
from :data:`UNIT_CANDIDATES` so that the body's height is plausible; the up
axis is the axis along which the head lies above the ankles.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ..skeleton import JOINTS, PARENTS
from .clip import MocapClip, MocapError


@dataclass(frozen=True)
class Rig:
    name: str
    description: str
    sides: tuple[str, str]                 #: tokens replacing {s} for left and right
    table: dict                            #: canonical joint (with {side} = left/right) -> expression
    skip_first_frame: bool = False         #: the exporter prepended a T-pose frame
    strip_prefix: tuple[str, ...] = field(default=())   #: name prefixes to ignore (e.g. mixamorig:)


def _limbs(hip, knee, ankle, foot, collar, shoulder, elbow, wrist, hand):
    return {'{side}_hip': hip, '{side}_knee': knee, '{side}_ankle': ankle, '{side}_foot': foot,
            '{side}_collar': collar, '{side}_shoulder': shoulder, '{side}_elbow': elbow,
            '{side}_wrist': wrist, '{side}_hand': hand}


RIGS: tuple[Rig, ...] = (
    Rig('iclone_cc', 'Reallusion iClone CC_Base rig (CMU conversions by iClone)', ('L', 'R'), {
        'pelvis': 'CC_Base_Hip', 'spine1': 'CC_Base_Waist', 'spine2': 'CC_Base_Spine01',
        'spine3': 'CC_Base_Spine02', 'neck': 'CC_Base_NeckTwist01', 'head': 'CC_Base_Head',
        **_limbs('CC_Base_{s}_Thigh', 'CC_Base_{s}_Calf', 'CC_Base_{s}_Foot', 'CC_Base_{s}_ToeBase',
                 'CC_Base_{s}_Clavicle', 'CC_Base_{s}_Upperarm', 'CC_Base_{s}_Forearm',
                 'CC_Base_{s}_Hand', ['CC_Base_{s}_Mid1', 'CC_Base_{s}_Hand_end'])},
        skip_first_frame=True),
    Rig('cgspeed_daz', 'CMU BVH conversion by cgspeed, Daz naming (hip, abdomen, lThigh, ...)', ('l', 'r'), {
        'pelvis': 'hip', 'spine1': 'abdomen', 'spine2': ('lerp', 'abdomen', 'chest', 0.5), 'spine3': 'chest',
        'neck': 'neck', 'head': 'head',
        **_limbs('{s}Thigh', '{s}Shin', '{s}Foot', ['{s}Foot_end', '{s}Toe'], ('lerp', '{s}Collar', '{s}Shldr', 0.3),
                 '{s}Shldr', '{s}ForeArm', '{s}Hand', ['{s}Mid1', '{s}Hand_end'])}),
    Rig('cgspeed_motionbuilder', 'MotionBuilder naming (Hips, LeftUpLeg, Spine, Spine1, Neck1, ...): '
        'cgspeed CMU conversions and 21-joint retargets of them',
        ('Left', 'Right'), {
            'pelvis': 'Hips', 'spine1': 'Spine', 'spine2': ('lerp', 'Spine', 'Spine1', 0.5), 'spine3': 'Spine1',
            'neck': 'Neck1', 'head': 'Head',
            **_limbs('{s}UpLeg', '{s}Leg', '{s}Foot', '{s}ToeBase', ('lerp', '{s}Shoulder', '{s}Arm', 0.35),
                     '{s}Arm', '{s}ForeArm', '{s}Hand', ['{s}HandIndex1_end', '{s}HandIndex1', '{s}Hand_end'])}),
    Rig('cmu_hip_knee', 'CMU BVH with LeftHip/LeftKnee naming (Hips, LeftHip, Chest, Chest2, ...)',
        ('Left', 'Right'), {
            'pelvis': 'Hips', 'spine1': 'Chest', 'spine2': ('lerp', 'Chest', 'Chest2', 0.5), 'spine3': 'Chest2',
            'neck': 'Neck', 'head': 'Head',
            **_limbs('{s}Hip', '{s}Knee', '{s}Ankle', '{s}Toe', ('lerp', '{s}Collar', '{s}Shoulder', 0.35),
                     '{s}Shoulder', '{s}Elbow', '{s}Wrist', ['{s_lower}hand', '{s}Wrist_end'])}),
    Rig('fair27', 'Meta FAIR 27-joint rig (Hips, Spine..Spine3, LeftUpLeg, ...)', ('Left', 'Right'), {
        'pelvis': 'Hips', 'spine1': 'Spine1', 'spine2': 'Spine2', 'spine3': 'Spine3', 'neck': 'Neck',
        'head': 'Head',
        **_limbs('{s}UpLeg', '{s}Leg', '{s}Foot', '{s}ToeBase', '{s}Shoulder', '{s}Arm', '{s}ForeArm',
                 '{s}Hand', ['{s}HandEnd', '{s}Hand_end'])}),
    Rig('mixamo', 'Mixamo-like rig (Hips, Spine, Spine1, Spine2, LeftUpLeg, ...; optional mixamorig: prefix)',
        ('Left', 'Right'), {
            'pelvis': 'Hips', 'spine1': 'Spine', 'spine2': 'Spine1', 'spine3': 'Spine2', 'neck': 'Neck',
            'head': 'Head',
            **_limbs('{s}UpLeg', '{s}Leg', '{s}Foot', '{s}ToeBase', '{s}Shoulder', '{s}Arm', '{s}ForeArm',
                     '{s}Hand', ['{s}HandMiddle1', '{s}HandIndex1', '{s}Hand_end'])},
        strip_prefix=('mixamorig:', 'mixamorig_')),
    Rig('cmu_asf', 'CMU ASF/AMC skeleton (root, lhipjoint, lfemur, ...; joints are bone ends)', ('l', 'r'), {
        'pelvis': 'root', 'spine1': 'lowerback', 'spine2': 'upperback', 'spine3': 'thorax',
        'neck': 'lowerneck', 'head': 'upperneck',
        **_limbs('{s}hipjoint', '{s}femur', '{s}tibia', '{s}foot', ('lerp', 'thorax', '{s}clavicle', 0.35),
                 '{s}clavicle', '{s}humerus', '{s}radius', ['{s}hand', '{s}wrist'])}),
)

#: Candidate length units in metres per file unit, tried when a file does not state its unit.
UNIT_CANDIDATES = {'m': 1.0, 'dm': 0.1, 'cm': 0.01, 'mm': 0.001, 'inch': 0.0254,
                   'cmu (1/0.45 inch)': 0.0254 / 0.45}

#: Stature range accepted when choosing a unit (metres).
HEIGHT_RANGE = (0.9, 2.3)


def _canonical_table(rig: Rig) -> dict[str, object]:
    out = {}
    for key, expr in rig.table.items():
        if '{side}' in key:
            for side, tok in zip(('left', 'right'), rig.sides):
                out[key.replace('{side}', side)] = _subst(expr, tok)
        else:
            out[key] = expr
    return out


def _subst(expr, tok):
    if isinstance(expr, str):
        return expr.replace('{s}', tok).replace('{s_lower}', tok[0].lower())
    if isinstance(expr, tuple):
        return ('lerp', _subst(expr[1], tok), _subst(expr[2], tok), expr[3])
    return [_subst(e, tok) for e in expr]


def _resolve(expr, index: dict[str, int]):
    """A function positions -> (F, 3) for ``expr``, or None when a name is missing."""
    if isinstance(expr, str):
        if expr not in index:
            return None
        j = index[expr]
        return lambda p: p[:, j]
    if isinstance(expr, tuple):
        a, b = _resolve(expr[1], index), _resolve(expr[2], index)
        if a is None or b is None:
            return None
        t = float(expr[3])
        return lambda p: (1 - t) * a(p) + t * b(p)
    for alt in expr:
        f = _resolve(alt, index)
        if f is not None:
            return f
    return None


def _describe(expr) -> str:
    if isinstance(expr, str):
        return expr
    if isinstance(expr, tuple):
        return f'{expr[1]} and {expr[2]}'
    return ' or '.join(_describe(e) for e in expr)


def match_rig(clip: MocapClip, rig_name: str | None = None) -> tuple[Rig, dict]:
    """The rig of ``clip`` and its resolved canonical table; MocapError for unknown rigs."""
    best = None
    for rig in RIGS:
        if rig_name and rig.name != rig_name:
            continue
        names = [n for n in clip.joint_names]
        for pre in rig.strip_prefix:
            names = [n[len(pre):] if n.startswith(pre) else n for n in names]
        index = {n: i for i, n in enumerate(names)}
        table = _canonical_table(rig)
        funcs = {j: _resolve(table[j], index) for j in JOINTS}
        missing = [j for j in JOINTS if funcs[j] is None]
        if not missing:
            return rig, funcs
        if best is None or len(missing) < len(best[1]):
            best = (rig, missing, table)
    if rig_name and best is None:
        raise MocapError(f'unknown rig {rig_name!r}; known: {", ".join(r.name for r in RIGS)}')
    rig, missing, table = best
    wants = '; '.join(f'{j} (needs {_describe(table[j])})' for j in missing)
    raise MocapError(
        f'{clip.path}: no known rig matches its joints. Closest is {rig.name!r}, which could not map '
        f'{len(missing)} canonical joints: {wants}. The file has: {", ".join(clip.joint_names)}. '
        'Add a rig to physguide_physics/mocap/rigs.py')


def _up_rotation(vec: np.ndarray) -> np.ndarray:
    """A proper rotation taking the signed principal axis of ``vec`` to +z."""
    axis = int(np.argmax(np.abs(vec)))
    sign = np.sign(vec[axis])
    rot = {0: np.array([[0, 0, -1], [0, 1, 0], [1, 0, 0.0]]),     # +x -> +z
           1: np.array([[1, 0, 0], [0, 0, -1], [0, 1, 0.0]]),     # +y -> +z
           2: np.eye(3)}[axis]
    if sign < 0:
        rot = np.diag([1.0, -1.0, -1.0]) @ rot                       # flip about x: -axis -> +z
    return rot


def stature_units(canonical: np.ndarray) -> float:
    """Standing height in file units from bone lengths (pose-invariant): the ankle-to-head chain
    plus the ankle height and the head's top, from anthropometric proportions."""
    pos = canonical
    chain = [('left_ankle', 'left_knee'), ('left_knee', 'left_hip'), ('left_hip', 'pelvis'),
             ('pelvis', 'spine1'), ('spine1', 'spine2'), ('spine2', 'spine3'), ('spine3', 'neck'),
             ('neck', 'head')]
    total = 0.0
    for a, b in chain:
        d = np.linalg.norm(pos[:, JOINTS.index(a)] - pos[:, JOINTS.index(b)], axis=-1)
        total += float(np.median(d))
    # pelvis-hip is mostly lateral: count its vertical share only (about 45 %); ankle height and
    # head joint to vertex add about 17 % of stature (Winter 2009, segment proportions)
    hip = np.median(np.linalg.norm(pos[:, JOINTS.index('left_hip')] - pos[:, JOINTS.index('pelvis')], axis=-1))
    return (total - 0.55 * float(hip)) / 0.83


def _repair_degenerate(canon: np.ndarray, path: str) -> np.ndarray:
    """Rigs whose hand end site sits on the wrist get a hand half a forearm beyond the wrist;
    any other bone of zero length is an error."""
    idx = {n: i for i, n in enumerate(JOINTS)}
    scale = np.median(np.linalg.norm(canon[:, idx['head']] - canon[:, idx['pelvis']], axis=-1))
    for side in ('left', 'right'):
        hand, wrist, elbow = idx[f'{side}_hand'], idx[f'{side}_wrist'], idx[f'{side}_elbow']
        if np.median(np.linalg.norm(canon[:, hand] - canon[:, wrist], axis=-1)) < 1e-3 * scale:
            canon[:, hand] = canon[:, wrist] + 0.5 * (canon[:, wrist] - canon[:, elbow])
    lengths = np.median(np.linalg.norm(canon[:, 1:] - canon[:, list(PARENTS[1:])], axis=-1), axis=0)
    short = [JOINTS[i + 1] for i in np.where(lengths < 1e-3 * scale)[0]]
    if short:
        raise MocapError(f'{path}: the mapping gives zero-length bones ending at {", ".join(short)}')
    return canon


@dataclass
class CanonicalMotion:
    """Canonical 24-joint positions in metres, world z up, at the clip's rate."""

    name: str
    path: str
    rig: str
    positions: np.ndarray      #: (F, 24, 3) metres, z up
    fps: float
    meters_per_unit: float
    unit: str
    up_axis: str
    height_m: float


UP_AXES = ('+x', '-x', '+y', '-y', '+z', '-z')


def to_canonical(clip: MocapClip, rig_name: str | None = None, unit: float | None = None,
                 up: str | None = None) -> CanonicalMotion:
    """Map a clip onto the canonical skeleton, in metres with z up.

    ``unit`` (metres per file unit) and ``up`` (one of :data:`UP_AXES`) override what is
    inferred from the file.
    """
    if clip.frames == 0:
        raise MocapError(f'{clip.path}: no frames')
    finite = np.isfinite(clip.positions).all(axis=(1, 2))
    if not finite.all():
        bad = np.where(~finite)[0]
        raise MocapError(f'{clip.path}: NaN or infinite joint positions in {len(bad)} of {clip.frames} frames '
                         f'(first: frame {bad[0]})')
    rig, funcs = match_rig(clip, rig_name)
    pos = clip.positions[1:] if rig.skip_first_frame and clip.frames > 1 else clip.positions
    canon = np.stack([funcs[j](pos) for j in JOINTS], axis=1)      # (F, 24, 3) file units
    canon = _repair_degenerate(canon, clip.path)
    up_vec = np.mean(canon[:, JOINTS.index('head')] - 0.5 * (canon[:, JOINTS.index('left_ankle')]
                                                              + canon[:, JOINTS.index('right_ankle')]), axis=0)
    if up is not None:
        if up not in UP_AXES:
            raise MocapError(f'up axis {up!r}: use one of {", ".join(UP_AXES)}')
        up_vec = np.zeros(3)
        up_vec['xyz'.index(up[1])] = 1.0 if up[0] == '+' else -1.0
    rot = _up_rotation(up_vec)
    up_name = ('+' if up_vec[np.argmax(np.abs(up_vec))] > 0 else '-') + 'xyz'[int(np.argmax(np.abs(up_vec)))]
    height_units = stature_units(canon)
    if unit is None:
        unit = clip.meters_per_unit
    if unit is not None:
        unit_name = 'given'
    else:
        target = np.sqrt(HEIGHT_RANGE[0] * HEIGHT_RANGE[1])
        unit_name, unit = min(UNIT_CANDIDATES.items(),
                              key=lambda kv: abs(np.log(height_units * kv[1] / target)))
        h = height_units * unit
        if not (HEIGHT_RANGE[0] <= h <= HEIGHT_RANGE[1]):
            raise MocapError(f'{clip.path}: cannot infer the length unit: the body is {height_units:.3g} '
                             f'file units tall, which is no plausible height in any of '
                             f'{", ".join(UNIT_CANDIDATES)}; give the unit explicitly')
    out = np.einsum('ij,fkj->fki', rot, canon) * unit
    if not np.all(np.isfinite(out)):
        raise MocapError(f'{clip.path}: non-finite joint positions after mapping')
    return CanonicalMotion(clip.name, clip.path, rig.name, out, clip.fps, float(unit), unit_name,
                           up_name, float(height_units * unit))


def resample(positions: np.ndarray, fps_in: float, fps_out: float = 30.0) -> np.ndarray:
    """Linear resampling of (F, ...) frames from ``fps_in`` to ``fps_out``."""
    n = positions.shape[0]
    if n < 2 or abs(fps_in - fps_out) < 1e-6:
        return positions.copy()
    duration = (n - 1) / fps_in
    t_out = np.arange(0.0, duration + 1e-9, 1.0 / fps_out)
    src = t_out * fps_in
    i0 = np.clip(np.floor(src).astype(int), 0, n - 1)
    i1 = np.clip(i0 + 1, 0, n - 1)
    w = (src - i0).reshape((-1,) + (1,) * (positions.ndim - 1))
    return (1 - w) * positions[i0] + w * positions[i1]

