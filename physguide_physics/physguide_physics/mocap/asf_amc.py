"""ASF/AMC reader (Acclaim skeleton + motion, as in the CMU database); ROS-free.

Joint positions are the root position and the end point of every bone (for
CMU data, ``lfemur``'s end is the knee). Conventions (Acclaim): a bone's
``axis a b c XYZ`` and its ``dof rx ry rz`` values are rotations about fixed
axes applied in the listed order, i.e. R = Rz Ry Rx for "XYZ"; a bone's local
rotation is C M C^-1 with C from its axis; its end is its parent's end plus
the global rotation times ``direction * length``. ``length`` in ``:units`` is
the Acclaim scale: one file unit is (1 / length) inches.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ..rotations import euler_to_matrix
from .clip import MocapClip, MocapError
from .files import logical_stem, read_text

INCH = 0.0254


def _fixed_axes(angles_deg: np.ndarray, order: str) -> np.ndarray:
    """Rotations about fixed axes in ``order`` ('xyz': x first): R = R_o[2] R_o[1] R_o[0]."""
    order = order.lower()
    return euler_to_matrix(np.deg2rad(np.asarray(angles_deg)[..., ::-1]), order[::-1])


def read_asf(path: str | Path) -> dict:
    """Parse an ASF file into a dict: units, root, bones (name -> dict), children (name -> list)."""
    path = Path(path)
    lines = read_text(path).splitlines()
    units = {'mass': 1.0, 'length': 1.0, 'angle': 'deg'}
    root = {'order': ['tx', 'ty', 'tz', 'rx', 'ry', 'rz'], 'axis': 'xyz',
            'position': np.zeros(3), 'orientation': np.zeros(3)}
    bones, children = {}, {}
    section = None
    bone = None
    for lineno, raw in enumerate(lines, 1):
        line = raw.split('#')[0].strip()
        if not line:
            continue
        if line.startswith(':'):
            section = line.split()[0][1:].lower()
            continue
        t = line.split()
        try:
            if section == 'units' and len(t) >= 2:
                units[t[0]] = t[1] if t[0] == 'angle' else float(t[1])
            elif section == 'root':
                if t[0] == 'order':
                    root['order'] = [x.lower() for x in t[1:]]
                elif t[0] == 'axis':
                    root['axis'] = t[1].lower()
                elif t[0] in ('position', 'orientation'):
                    root[t[0]] = np.array([float(x) for x in t[1:4]])
            elif section == 'bonedata':
                if t[0] == 'begin':
                    bone = {'dof': [], 'axis': np.zeros(3), 'axis_order': 'xyz'}
                elif t[0] == 'end':
                    if 'name' not in bone or 'direction' not in bone or 'length' not in bone:
                        raise MocapError(f'{path}: line {lineno}: bone without name, direction or length')
                    bones[bone['name']] = bone
                    bone = None
                elif bone is not None:
                    if t[0] == 'name':
                        bone['name'] = t[1]
                    elif t[0] == 'direction':
                        bone['direction'] = np.array([float(x) for x in t[1:4]])
                    elif t[0] == 'length':
                        bone['length'] = float(t[1])
                    elif t[0] == 'axis':
                        bone['axis'] = np.array([float(x) for x in t[1:4]])
                        bone['axis_order'] = t[4].lower() if len(t) > 4 else 'xyz'
                    elif t[0] == 'dof':
                        bone['dof'] = [x.lower() for x in t[1:]]
            elif section == 'hierarchy' and t[0] not in ('begin', 'end'):
                children.setdefault(t[0], []).extend(t[1:])
        except (ValueError, IndexError):
            raise MocapError(f'{path}: line {lineno}: cannot parse {line!r}') from None
    if not bones:
        raise MocapError(f'{path}: no :bonedata (not an ASF file?)')
    unknown = sorted({c for cs in children.values() for c in cs} - set(bones))
    if unknown:
        raise MocapError(f'{path}: :hierarchy names bones that are not defined: {", ".join(unknown)}')
    return {'units': units, 'root': root, 'bones': bones, 'children': children, 'path': str(path)}


def read_amc(path: str | Path, skeleton: dict) -> dict[str, np.ndarray]:
    """Parse an AMC file against its skeleton: name -> (F, dof) degrees (or radians per :units)."""
    path = Path(path)
    lines = read_text(path).splitlines()
    dofs = {name: len(b['dof']) for name, b in skeleton['bones'].items()}
    dofs['root'] = len(skeleton['root']['order'])
    frames: list[dict] = []
    for lineno, raw in enumerate(lines, 1):
        line = raw.strip()
        if not line or line.startswith(('#', ':')):
            continue
        t = line.split()
        if len(t) == 1 and t[0].isdigit():
            frames.append({})
            continue
        if not frames:
            raise MocapError(f'{path}: line {lineno}: values before the first frame number')
        name = t[0]
        if name not in dofs:
            raise MocapError(f'{path}: line {lineno}: bone {name!r} is not in the skeleton {skeleton["path"]}')
        if len(t) - 1 != dofs[name]:
            raise MocapError(f'{path}: line {lineno}: {name} has {len(t) - 1} values, the skeleton '
                             f'gives it {dofs[name]} degrees of freedom')
        try:
            vals = np.array([float(x) for x in t[1:]])
        except ValueError:
            raise MocapError(f'{path}: line {lineno}: a value is not a number') from None
        if not np.all(np.isfinite(vals)):
            raise MocapError(f'{path}: frame {len(frames)}: {name} has NaN or infinite values')
        frames[-1][name] = vals
    if not frames:
        raise MocapError(f'{path}: no frames')
    if 'root' not in frames[-1]:
        frames.pop()          # a truncated last frame
        if not frames:
            raise MocapError(f'{path}: no complete frame')
    out = {}
    for name, n in dofs.items():
        out[name] = np.array([f.get(name, np.zeros(n)) for f in frames]).reshape(len(frames), n)
    return out


def read_asf_amc(asf: str | Path, amc: str | Path, fps: float = 120.0) -> MocapClip:
    """Joint positions of an AMC motion on its ASF skeleton (file units; see :data:`INCH`)."""
    sk = read_asf(asf)
    motion = read_amc(amc, sk)
    to_deg = 1.0 if str(sk['units'].get('angle', 'deg')).startswith('deg') else 180.0 / np.pi
    n = motion['root'].shape[0]
    root = sk['root']
    rv = dict(zip(root['order'], motion['root'].T))
    root_pos = root['position'] + np.stack([rv.get('tx', 0), rv.get('ty', 0), rv.get('tz', 0)], -1)
    c_root = _fixed_axes(root['orientation'] * to_deg, root['axis'])
    m_root = _fixed_axes(np.stack([rv.get('rx', np.zeros(n)), rv.get('ry', np.zeros(n)),
                                   rv.get('rz', np.zeros(n))], -1) * to_deg, 'xyz')
    names, parents = ['root'], [-1]
    g_rot = {'root': c_root @ m_root @ c_root.T}
    g_pos = {'root': root_pos}
    rest = {'root': root['position'].copy()}
    order = []
    queue = ['root']
    while queue:
        parent = queue.pop(0)
        for child in sk['children'].get(parent, []):
            order.append((parent, child))
            queue.append(child)
    for parent, name in order:
        b = sk['bones'][name]
        c = _fixed_axes(b['axis'] * to_deg, b['axis_order'])
        angles = np.zeros((n, 3))
        for k, d in enumerate(b['dof']):
            if d in ('rx', 'ry', 'rz'):
                angles[:, 'xyz'.index(d[1])] = motion[name][:, k] * to_deg
        local = c @ _fixed_axes(angles, 'xyz') @ c.T
        g_rot[name] = g_rot[parent] @ local
        vec = b['direction'] * b['length']
        g_pos[name] = g_pos[parent] + np.einsum('fij,j->fi', g_rot[name], vec)
        rest[name] = rest[parent] + vec
        names.append(name)
        parents.append(names.index(parent))
    positions = np.stack([g_pos[nm] for nm in names], axis=1)
    return MocapClip(logical_stem(amc), str(amc), names, parents, positions, float(fps),
                     np.stack([rest[nm] for nm in names]),
                     meters_per_unit=INCH / float(sk['units'].get('length', 1.0)))
