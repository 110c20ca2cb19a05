"""Test fixture: a tiny FBX 7.4 scene (a joint chain with keyed Lcl Rotation and a keyed root
Lcl Translation), written by our own serializer as ASCII or binary. Not a general FBX writer:
just enough of the format for ufbx to read a skeleton and one take."""

import struct

import numpy as np

KTIME = 46186158000          # FBX time units per second


class Arr:
    """An array property: kind 'l' (int64), 'i' (int32), 'f' (float32) or 'd' (float64)."""

    def __init__(self, kind, values):
        self.kind, self.values = kind, list(values)


def _p(*vals):
    return ('P', list(vals), [])


def scene(joints, fps, rotations, root_translation):
    """Node tree of the scene: joints [(name, parent, rest translation)], rotations (J, F, 3)
    Euler XYZ degrees, root_translation (F, 3)."""
    n = len(root_translation)
    stop = round((n - 1) * KTIME / fps)
    times = Arr('l', [round(k * KTIME / fps) for k in range(n)])
    objects, conns = [], []
    uid = iter(range(1000, 1 << 30))
    stack, layer = next(uid), next(uid)
    objects.append(('AnimationStack', [stack, 'take1\x00\x01AnimStack', ''], [
        ('Properties70', [], [_p('LocalStart', 'KTime', 'Time', '', 0), _p('LocalStop', 'KTime', 'Time', '', stop)])]))
    objects.append(('AnimationLayer', [layer, 'BaseLayer\x00\x01AnimLayer', ''], []))
    conns.append(['OO', layer, stack])
    ids = []
    for j, (name, parent, t) in enumerate(joints):
        mid, aid = next(uid), next(uid)
        ids.append(mid)
        objects.append(('NodeAttribute', [aid, f'{name}\x00\x01NodeAttribute', 'LimbNode'],
                        [('TypeFlags', ['Skeleton'], [])]))
        objects.append(('Model', [mid, f'{name}\x00\x01Model', 'LimbNode'], [
            ('Version', [232], []),
            ('Properties70', [], [_p('Lcl Translation', 'Lcl Translation', '', 'A', *map(float, t))])]))
        conns += [['OO', aid, mid], ['OO', mid, 0 if parent < 0 else ids[parent]]]
        chans = [('Lcl Rotation', 'R', np.asarray(rotations[j]))]
        if parent < 0:
            chans.append(('Lcl Translation', 'T', np.asarray(root_translation)))
        for prop, short, vals in chans:
            cn = next(uid)
            objects.append(('AnimationCurveNode', [cn, f'{short}\x00\x01AnimCurveNode', ''], [
                ('Properties70', [], [_p(f'd|{a}', 'Number', '', 'A', 0.0) for a in 'XYZ'])]))
            conns += [['OO', cn, layer], ['OP', cn, mid, prop]]
            for a, axis in enumerate('XYZ'):
                cv = next(uid)
                objects.append(('AnimationCurve', [cv, '\x00\x01AnimCurve', ''], [
                    ('Default', [0.0], []), ('KeyVer', [4008], []), ('KeyTime', [times], []),
                    ('KeyValueFloat', [Arr('f', vals[:, a])], []), ('KeyAttrFlags', [Arr('i', [8456])], []),
                    ('KeyAttrDataFloat', [Arr('f', [0, 0, 0, 0])], []), ('KeyAttrRefCount', [Arr('i', [n])], [])]))
                conns.append(['OP', cv, cn, f'd|{axis}'])
    settings = [_p('UpAxis', 'int', 'Integer', '', 1), _p('UnitScaleFactor', 'double', 'Number', '', 1.0),
                _p('TimeMode', 'enum', '', '', 14), _p('CustomFrameRate', 'double', 'Number', '', float(fps))]
    return [('FBXHeaderExtension', [], [('FBXHeaderVersion', [1003], []), ('FBXVersion', [7400], [])]),
            ('GlobalSettings', [], [('Version', [1000], []), ('Properties70', [], settings)]),
            ('Objects', [], objects),
            ('Connections', [], [('C', c, []) for c in conns])]


def _ascii_value(v):
    if isinstance(v, str):
        if '\x00\x01' in v:
            name, cls = v.split('\x00\x01')
            v = f'{cls}::{name}'
        return f'"{v}"'
    if isinstance(v, Arr):
        return f'*{len(v.values)} {{\n a: ' + ','.join(repr(float(x)) if v.kind in 'fd' else str(int(x))
                                                       for x in v.values) + '\n}'
    return repr(v)


def to_ascii(tree) -> str:
    lines = ['; FBX 7.4.0 project file']

    def emit(node, depth):
        name, props, kids = node
        pad = '\t' * depth
        head = f'{pad}{name}: ' + ', '.join(_ascii_value(p) for p in props)
        if kids or not props:
            lines.append(head + ' {')
            for k in kids:
                emit(k, depth + 1)
            lines.append(pad + '}')
        else:
            lines.append(head)
    for node in tree:
        emit(node, 0)
    return '\n'.join(lines) + '\n'


def _bin_prop(v) -> bytes:
    if isinstance(v, bool):
        return b'C' + struct.pack('<?', v)
    if isinstance(v, int):
        return b'L' + struct.pack('<q', v) if abs(v) >= 1 << 31 or v >= 1000 else b'I' + struct.pack('<i', v)
    if isinstance(v, float):
        return b'D' + struct.pack('<d', v)
    if isinstance(v, str):
        raw = v.encode()
        return b'S' + struct.pack('<I', len(raw)) + raw
    fmt = {'l': 'q', 'i': 'i', 'f': 'f', 'd': 'd'}[v.kind]
    data = struct.pack(f'<{len(v.values)}{fmt}', *v.values)
    return v.kind.encode() + struct.pack('<III', len(v.values), 0, len(data)) + data


def to_binary(tree) -> bytes:
    out = bytearray(b'Kaydara FBX Binary  \x00\x1a\x00' + struct.pack('<I', 7400))

    def emit(node):
        name, props, kids = node
        start = len(out)
        plist = b''.join(_bin_prop(p) for p in props)
        out.extend(b'\x00' * 12)
        out.extend(struct.pack('<B', len(name)) + name.encode() + plist)
        if kids or not props:
            for k in kids:
                emit(k)
            out.extend(b'\x00' * 13)
        struct.pack_into('<III', out, start, len(out), len(props), len(plist))
    for node in tree:
        emit(node)
    out.extend(b'\x00' * 13)
    return bytes(out)
