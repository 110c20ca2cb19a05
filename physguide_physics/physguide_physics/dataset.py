"""``physguide data build``: motion capture files -> retargeted humanoid motion at 30 fps (ROS-free).

For every BVH file and every AMC file (with the ASF in its folder) under ``--mocap``:

1. read it and map it onto the canonical skeleton (metres, z up; :mod:`.mocap.rigs`);
2. resample to 30 fps;
3. fit one body per subject, source folder and skeleton (bone lengths over all of that
   subject's clips there that share a skeleton: the same CMU subject converted by different
   tools has different proportions) and generate its humanoid (:mod:`.humanoid`);
4. retarget every clip onto its subject's humanoid (:mod:`.retarget`).

Outputs under ``--out``: ``clips/<clip id>.npz`` (qpos, joints, rotations_6d, root,
contacts, targets, fps, subject, split), ``bodies/<body id>.json|.xml|.urdf`` and
``index.json`` (clips, splits, bodies); with ``--json`` a report of frames, duration and
retargeting error per clip. A cache under ``<out>/cache`` keyed by the input files' hashes
and the hash of this package's code makes a second run skip unchanged clips.

Subjects and splits (by subject, stable): a file named ``<number>_<number>...`` is CMU
subject ``cmu<number>``; any other file's subject is its folder relative to ``--mocap``.
CMU subjects 7 and 94 and the folder ``.../fair1`` (Meta's optical captures) are the test
split; CMU subjects 1 and 3 validation; CMU subjects 2, 5, 6, 12 and the folders ``content``
(21-joint retargets), ``rokoko``, ``cmu1`` and ``example-threejs/bvh`` training. Any other
subject goes by the CRC-32 of its name: test when it is 0 modulo 10, validation when 1.
"""

from __future__ import annotations

import hashlib
import json
import re
import zlib
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .humanoid import BodyDims, build_humanoid
from .mocap.asf_amc import read_asf_amc
from .mocap.bvh import read_bvh
from .mocap.clip import MocapError
from .mocap.rigs import resample, to_canonical
from .retarget import IKConfig, Retargeter

CODE_VERSION = 'physguide-data-1'
FPS = 30.0
TEST_SUBJECTS = {'cmu7', 'cmu94'}
VAL_SUBJECTS = {'cmu1', 'cmu3'}
TRAIN_SUBJECTS = {'cmu2', 'cmu5', 'cmu6', 'cmu12'}
TEST_FOLDERS = ('fair1',)
TRAIN_FOLDERS = ('content', 'rokoko', 'cmu1', 'example-threejs/bvh')


@dataclass(frozen=True)
class Source:
    """One input clip."""

    path: Path                 #: the BVH or AMC file
    skeleton: Path | None      #: the ASF for an AMC file
    clip_id: str               #: unique id from the path relative to the mocap root
    subject: str               #: subject (for the split)
    body_id: str               #: subject within its source folder (one body per skeleton of it)


def split_of(subject: str) -> str:
    """'train', 'val' or 'test' for a subject (see the module docstring)."""
    def in_folders(folders):
        return any(subject == f or subject.endswith('/' + f) for f in folders)
    if subject in TEST_SUBJECTS or in_folders(TEST_FOLDERS):
        return 'test'
    if subject in VAL_SUBJECTS:
        return 'val'
    if subject in TRAIN_SUBJECTS or in_folders(TRAIN_FOLDERS):
        return 'train'
    return {0: 'test', 1: 'val'}.get(zlib.crc32(subject.encode()) % 10, 'train')


def discover(mocap_dir: str | Path) -> list[Source]:
    """All BVH and AMC clips under ``mocap_dir`` (sorted, so ids and order are stable)."""
    root = Path(mocap_dir)
    if not root.is_dir():
        raise MocapError(f'{root}: not a directory of motion capture files')
    out = []
    for path in sorted(root.rglob('*')):
        suffix = path.suffix.lower()
        if suffix not in ('.bvh', '.amc') or not path.is_file():
            continue
        rel = path.relative_to(root)
        folder = rel.parent.as_posix() or '.'
        asf = None
        if suffix == '.amc':
            asfs = sorted(path.parent.glob('*.asf')) + sorted(path.parent.glob('*.ASF'))
            prefix = path.stem.split('_')[0]
            same = [a for a in asfs if a.stem == prefix]
            if same:
                asf = same[0]
            elif len(asfs) == 1:
                asf = asfs[0]
            else:
                raise MocapError(f'{path}: no matching .asf skeleton in its folder '
                                 f'(expected {prefix}.asf or a single .asf)')
        m = re.match(r'^(\d+)_\d+', path.stem)
        subject = f'cmu{int(m.group(1))}' if m else folder
        clip_id = re.sub(r'[^A-Za-z0-9_.-]+', '_', rel.with_suffix('').as_posix().replace('/', '__'))
        out.append(Source(path, asf, clip_id, subject, subject if subject == folder else f'{folder}:{subject}'))
    if not out:
        raise MocapError(f'{root}: no .bvh or .amc files found')
    return out


def _code_hash() -> str:
    """Hash of the code that produces the outputs, so that the cache never serves stale results."""
    here = Path(__file__).resolve().parent
    h = hashlib.sha256(CODE_VERSION.encode())
    for src in sorted([*here.glob('*.py'), *(here / 'mocap').glob('*.py')]):
        h.update(src.read_bytes())
    return h.hexdigest()


def _hash_files(*paths) -> str:
    h = hashlib.sha256(_code_hash().encode())
    for p in paths:
        if p is not None:
            h.update(Path(p).read_bytes())
    return h.hexdigest()[:20]


def _body_key(src: Source, positions: np.ndarray) -> str:
    """Subject and folder plus a short hash of the clip's bone lengths (cm)."""
    from .skeleton import PARENTS
    lengths = np.median(np.linalg.norm(positions[:, 1:] - positions[:, list(PARENTS[1:])], axis=-1), axis=0)
    digest = hashlib.sha256(np.round(lengths * 100).astype(np.int64).tobytes()).hexdigest()[:6]
    return f'{src.body_id}:{digest}'


def load_canonical(src: Source, unit: float | None = None, up: str | None = None):
    """Canonical motion of one source at 30 fps: (positions (F, 24, 3), info dict)."""
    clip = read_asf_amc(src.skeleton, src.path) if src.skeleton else read_bvh(src.path)
    canon = to_canonical(clip, unit=unit, up=up)
    pos = resample(canon.positions, canon.fps, FPS)
    info = {'rig': canon.rig, 'unit': canon.unit, 'meters_per_unit': canon.meters_per_unit,
            'up_axis': canon.up_axis, 'height_m': canon.height_m, 'source_fps': canon.fps}
    return pos, info


def build(mocap_dir: str | Path, out_dir: str | Path, progress: bool = True,
          ik: IKConfig = IKConfig(), only: list[str] | None = None,
          unit: float | None = None, up: str | None = None) -> dict:
    """Build the dataset; returns the report (also written to ``<out>/index.json``).

    ``unit`` (metres per file unit) and ``up`` ('+y', ...) apply to every file when given.
    """
    from tqdm import tqdm
    out = Path(out_dir)
    for sub in ('clips', 'bodies', 'cache'):
        (out / sub).mkdir(parents=True, exist_ok=True)
    sources = discover(mocap_dir)
    if only:
        sources = [s for s in sources if any(o in s.clip_id for o in only)]
    report = {'mocap': str(mocap_dir), 'fps': FPS, 'code_version': CODE_VERSION, 'clips': [], 'failed': [],
              'bodies': {}}

    # 1. read and map every clip (cached by file hash)
    canon: dict[str, tuple] = {}
    for src in tqdm(sources, desc='read mocap', unit='clip', disable=not progress):
        key = _hash_files(src.path, src.skeleton) + (f'_u{unit:g}' if unit else '') + (f'_{up}' if up else '')
        cache = out / 'cache' / f'canon_{key}.npz'
        try:
            if cache.exists():
                z = np.load(cache, allow_pickle=False)
                pos, info = z['positions'], json.loads(str(z['info']))
            else:
                pos, info = load_canonical(src, unit, up)
                np.savez_compressed(cache, positions=pos, info=json.dumps(info))
            if len(pos) < 2:
                raise MocapError(f'{src.path}: fewer than 2 frames at {FPS:g} fps')
            canon[src.clip_id] = (src, pos, info, key)
        except (MocapError, ValueError) as err:
            report['failed'].append({'clip': src.clip_id, 'path': str(src.path), 'error': str(err)})

    # 2. one body per subject, folder and skeleton (bone lengths to the centimetre: files of one
    #    subject can come with different skeletons, e.g. one take converted by two tools)
    groups: dict[str, list] = {}
    for item in canon.values():
        groups.setdefault(_body_key(item[0], item[1]), []).append(item)
    bodies, body_of = {}, {}
    for body_id, items in groups.items():
        height = float(np.median([it[2]['height_m'] for it in items]))
        dims = BodyDims.fit(np.concatenate([it[1] for it in items]), height)
        hum = build_humanoid(dims, name=re.sub(r'[^A-Za-z0-9_]+', '_', body_id))
        safe = re.sub(r'[^A-Za-z0-9_.-]+', '_', body_id)
        (out / 'bodies' / f'{safe}.xml').write_text(hum.mjcf)
        (out / 'bodies' / f'{safe}.urdf').write_text(hum.urdf)
        (out / 'bodies' / f'{safe}.json').write_text(json.dumps(
            {'height': dims.height, 'mass': dims.mass,
             'offsets': {k: np.asarray(v).tolist() for k, v in dims.offsets.items()}}, indent=1))
        for it in items:
            body_of[it[0].clip_id] = body_id
        bodies[body_id] = (hum, safe, hashlib.sha256(hum.mjcf.encode()).hexdigest()[:12])
        report['bodies'][safe] = {'subject': items[0][0].subject, 'height_m': round(dims.height, 3),
                                  'mass_kg': round(dims.mass, 1), 'clips': len(items)}

    # 3. retarget (cached by clip hash and body)
    solvers = {}
    todo = sorted(canon.values(), key=lambda it: it[0].clip_id)
    bar = tqdm(todo, desc='retarget', unit='clip', disable=not progress)
    for src, pos, info, key in bar:
        bar.set_postfix_str(src.clip_id[-40:])
        hum, safe, body_hash = bodies[body_of[src.clip_id]]
        path = out / 'clips' / f'{src.clip_id}.npz'
        cache = out / 'cache' / f'ik_{key}_{body_hash}.json'
        split = split_of(src.subject)
        if cache.exists() and path.exists():
            entry = json.loads(cache.read_text())
        else:
            solver = solvers.get(safe) or solvers.setdefault(safe, Retargeter(hum, ik))
            res = solver.retarget(pos, FPS)
            np.savez_compressed(
                path, qpos=res.qpos.astype(np.float32), joints=res.joints.astype(np.float32),
                rotations_6d=res.rotations_6d.astype(np.float32), root=res.qpos[:, :7].astype(np.float32),
                contacts=res.contacts, sole_height=res.sole_height.astype(np.float32),
                targets=res.targets.astype(np.float32),
                fps=FPS, subject=src.subject, split=split, body=safe, source=str(src.path),
                qpos_names=np.array(hum.qpos_names()))
            err = res.error * 1000.0
            entry = {'clip': src.clip_id, 'path': str(src.path), 'subject': src.subject, 'split': split,
                     'body': safe, 'rig': info['rig'], 'unit': info['unit'], 'up_axis': info['up_axis'],
                     'source_fps': round(info['source_fps'], 3), 'frames': int(len(pos)),
                     'duration_s': round((len(pos) - 1) / FPS, 2),
                     'error_mean_mm': round(float(err.mean()), 2), 'error_max_mm': round(float(err.max()), 1),
                     'contact_ratio': [round(float(x), 3) for x in res.contacts.mean(axis=0)],
                     'floor_shift_m': round(res.floor_shift, 4),
                     'floor_slope': [round(res.floor_plane[1], 4), round(res.floor_plane[2], 4)]}
            cache.write_text(json.dumps(entry))
        report['clips'].append(entry)
    report['splits'] = {s: sorted({c['subject'] for c in report['clips'] if c['split'] == s})
                        for s in ('train', 'val', 'test')}
    report['frames'] = {s: int(sum(c['frames'] for c in report['clips'] if c['split'] == s))
                        for s in ('train', 'val', 'test')}
    (out / 'index.json').write_text(json.dumps(report, indent=1))
    return report


def format_report(report: dict) -> str:
    """A table of the clips for the terminal."""
    rows = [f'{"clip":<62} {"split":<5} {"rig":<22} {"frames":>6} {"dur s":>6} {"mean mm":>8} {"max mm":>7}']
    for c in report['clips']:
        rows.append(f'{c["clip"][-62:]:<62} {c["split"]:<5} {c["rig"]:<22} {c["frames"]:>6} '
                    f'{c["duration_s"]:>6.1f} {c["error_mean_mm"]:>8.1f} {c["error_max_mm"]:>7.1f}')
    for f in report['failed']:
        rows.append(f'FAILED {f["clip"]}: {f["error"]}')
    means = [c['error_mean_mm'] for c in report['clips']]
    if means:
        rows.append(f'{len(means)} clips, {sum(report["frames"].values())} frames at {report["fps"]:g} fps; '
                    f'mean retargeting error {np.mean(means):.1f} mm (clip means: median {np.median(means):.1f}, '
                    f'max {np.max(means):.1f}); frames per split: {report["frames"]}')
    return '\n'.join(rows)


def load_clip(path: str | Path) -> dict:
    """A built clip as a dict of arrays (and strings)."""
    z = np.load(path, allow_pickle=False)
    return {k: (z[k].item() if z[k].ndim == 0 else z[k]) for k in z.files}
