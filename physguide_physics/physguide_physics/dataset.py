"""``physguide data build``: motion capture files -> retargeted humanoid motion at 30 fps (ROS-free).

Inputs: every BVH, AMC (with its ASF) and FBX file under ``--mocap``, each also xz- or
gzip-compressed; a file's format comes from its content (:mod:`.mocap.files`), so a wrong or
missing suffix does not matter. For each:

1. read it and map it onto the canonical skeleton (metres, z up; :mod:`.mocap.rigs`);
2. resample to 30 fps;
3. fit one body per subject, source folder and skeleton (bone lengths over all of that
   subject's clips there that share a skeleton: the same CMU subject converted by different
   tools has different proportions) and generate its humanoid (:mod:`.humanoid`);
4. retarget every clip onto its subject's humanoid (:mod:`.retarget`).

Reading and retargeting run in worker processes. A file that cannot be used (no skeleton,
no frames, NaN values, an unknown rig, a reader that crashes) is skipped with its reason in
``report['failed']``; the rest is built.

The skeleton of an AMC file: the ASF its header names (``#!OML:ASF <path>``) when that file
exists; else an ASF named after the AMC (its whole name, the CMU subject number before the
first ``_`` -- ``16_04 - jump.amc`` -> ``16.asf`` --, or the name without trailing digits --
``charleston1.amc`` -> ``charleston.asf``) in its own folder; else the only ASF in its folder;
else such a name anywhere below its parent folder, then below the parent's parent, and so on
up to ``--mocap`` (the nearest wins).

Outputs under ``--out``: ``clips/<clip id>.npz`` (qpos, joints, rotations_6d, root,
contacts, targets, fps, subject, split), ``bodies/<body id>.json|.xml|.urdf`` and
``index.json`` (clips, failures, splits with their subjects, frames and hours, bodies); with
``--json`` the same report. A cache under ``<out>/cache`` keyed by the input files' hashes and
the hash of the code that produces the outputs makes a second run skip unchanged clips.

Subjects and splits (by subject, stable): a file named ``<number>_<number>...`` is CMU
subject ``cmu<number>``, and so is a renamed file that a ``MANIFEST.tsv`` above it lists with
such a ``cmu_trial`` (:func:`_manifest_trials`); any other file's subject is its folder
relative to ``--mocap``.
CMU subjects 7 and 94 and the folder ``.../fair1`` (Meta's optical captures) are the test
split; CMU subjects 1 and 3 validation; :data:`UNSEEN_SUBJECTS` the second held-out split
``unseen`` (activities the training mix lacks); CMU subjects 2, 5, 6, 12 and the folders
``content`` (21-joint retargets), ``rokoko``, ``cmu1`` and ``example-threejs/bvh`` training.
Any other subject goes by the CRC-32 of its name: test when it is 0 modulo 10, validation when 1.
The split is decided when the report is written, so changing these rules needs no rebuild.
"""

from __future__ import annotations

import functools
import hashlib
import json
import os
import re
import time
import warnings
import zlib
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .body import body_to_json
from .humanoid import BodyDims, build_humanoid
from .mocap.asf_amc import read_asf_amc
from .mocap.bvh import read_bvh
from .mocap.clip import MocapError
from .mocap.fbx import read_fbx
from .mocap.files import (COMPRESSED_SUFFIXES, MOTION_SUFFIXES, SKELETON_SUFFIXES, asf_hint, logical_stem,
                          logical_suffix, read_head, sniff)
from .mocap.rigs import resample, to_canonical
from .retarget import IKConfig, Retargeter

CODE_VERSION = 'physguide-data-2'
#: Clips whose mean retargeting error per joint exceeds this (mm) are not used (see :func:`build`).
MAX_ERROR_MM = 20.0
FPS = 30.0
SPLITS = ('train', 'val', 'test', 'unseen')
TEST_SUBJECTS = {'cmu7', 'cmu94'}
VAL_SUBJECTS = {'cmu1', 'cmu3'}
TRAIN_SUBJECTS = {'cmu2', 'cmu5', 'cmu6', 'cmu12'}
#: the second held-out split: whole subjects whose activities the training mix lacks (CMU index):
#: 49 dance and balance, 60 and 61 salsa, 135 martial arts (karate), 85 and 90 acrobatics
#: (flips, cartwheels, handstands), 140 getting up from the floor
UNSEEN_SUBJECTS = {'cmu49', 'cmu60', 'cmu61', 'cmu135', 'cmu85', 'cmu90', 'cmu140'}
#: modules whose code decides the canonical motion read from a file (their hash keys that cache)
_READ_MODULES = ('mocap/*.py', 'skeleton.py', 'rotations.py')
#: modules whose code decides a retargeted clip, given its canonical motion and its body
_RETARGET_MODULES = ('humanoid.py', 'retarget.py', 'skeleton.py', 'rotations.py')
#: a clip whose still feet stand deeper than IKConfig.contact_depth below the floor in this share
#: of its frames has more than one floor level (named in the build's summary)
UNEVEN_FLOOR = 0.05
TEST_FOLDERS = ('fair1',)
TRAIN_FOLDERS = ('content', 'rokoko', 'cmu1', 'example-threejs/bvh')


@dataclass(frozen=True)
class Source:
    """One input clip."""

    path: Path                 #: the BVH, AMC or FBX file (possibly compressed)
    skeleton: Path | None      #: the ASF for an AMC file
    clip_id: str               #: unique id from the path relative to the mocap root
    subject: str               #: subject (for the split)
    body_id: str               #: subject within its source folder (one body per skeleton of it)
    format: str = 'bvh'        #: 'bvh', 'amc' or 'fbx', from the file's content


def split_of(subject: str) -> str:
    """'train', 'val', 'test' or 'unseen' for a subject (see the module docstring)."""
    def in_folders(folders):
        return any(subject == f or subject.endswith('/' + f) for f in folders)
    if subject in TEST_SUBJECTS or in_folders(TEST_FOLDERS):
        return 'test'
    if subject in UNSEEN_SUBJECTS:
        return 'unseen'
    if subject in VAL_SUBJECTS:
        return 'val'
    if subject in TRAIN_SUBJECTS or in_folders(TRAIN_FOLDERS):
        return 'train'
    return {0: 'test', 1: 'val'}.get(zlib.crc32(subject.encode()) % 10, 'train')


def _skeleton_names(amc: Path) -> list[str]:
    """Lower-case ASF stems that may hold an AMC file's skeleton, most specific first:
    ``16_04 - jump`` -> 16_04 - jump, 16; ``charleston1`` -> charleston1, charleston."""
    stem = logical_stem(amc).strip()
    out = [stem]
    m = re.match(r'^(\d+)_', stem)
    if m:
        out += [m.group(1), str(int(m.group(1))), f'{int(m.group(1)):02d}']
    base = re.sub(r'[\s_\-]*\d+$', '', stem)
    if base and base != stem:
        out.append(base)
    head = re.split(r'[\s_\-]', stem)[0]
    if head and head not in out:
        out.append(head)
    return list(dict.fromkeys(o.lower() for o in out))


def find_skeleton(amc: Path, root: Path, skeletons: dict[Path, list[Path]]) -> Path:
    """The ASF of an AMC file (see the module docstring); MocapError saying where it looked.

    ``skeletons`` maps each folder under ``root`` to the ASF files in it."""
    names = _skeleton_names(amc)
    by_name = lambda files: sorted((f for f in files if logical_stem(f).lower() in names),   # noqa: E731
                                   key=lambda f: (names.index(logical_stem(f).lower()), str(f)))
    hint = None
    try:
        hint = asf_hint(read_head(amc, 4096).decode('utf-8', errors='replace'))
    except MocapError:
        pass
    if hint:
        for cand in (amc.parent / hint, Path(hint)):
            if cand.is_file():
                return Path(os.path.normpath(cand))
        # a path from the capture machine (CMU: F:\VICON\...\rory3.ASF): its file name is the hint
        names.insert(0, logical_stem(re.split(r'[\\/]', hint)[-1]).lower())
    own = skeletons.get(amc.parent, [])
    hits = by_name(own)
    if hits:
        return hits[0]
    if len(own) == 1:
        return own[0]
    folder = amc.parent
    while True:
        hits = by_name([f for d, fs in skeletons.items() if _is_under(d, folder) for f in fs])
        if hits:     # nearest first: the fewest folders between the skeleton and this level
            return min(hits, key=lambda f: (len(f.relative_to(folder).parts), names.index(logical_stem(f).lower()),
                                            str(f)))
        if folder == root or root not in folder.parents:
            break
        folder = folder.parent
    wanted = ', '.join(f'{n}.asf' for n in names)
    extra = f' (its header names {hint}, not found)' if hint else ''
    raise MocapError(f'{amc}: no skeleton found: looked for {wanted} in its folder, then under each parent '
                     f'folder up to {root}{extra}; put the ASF beside it or name it after the AMC')


def _is_under(path: Path, folder: Path) -> bool:
    return path == folder or folder in path.parents


def discover(mocap_dir: str | Path) -> tuple[list[Source], list[dict]]:
    """All motion clips under ``mocap_dir`` and the files that cannot be used, with why.

    Returns (sources sorted by path, failures as ``{'clip', 'path', 'error'}``). A file is a
    candidate when its name (without a ``.xz``/``.gz`` suffix) ends in .bvh, .amc, .fbx or .asf, or
    when it is compressed; its format is then taken from its content. MocapError only when
    ``mocap_dir`` is no directory or holds no candidate at all."""
    root = Path(mocap_dir)
    if not root.is_dir():
        raise MocapError(f'{root}: not a directory of motion capture files')
    motions, failed, manifests = [], [], []
    skeletons: dict[Path, list[Path]] = {}
    n_candidates = 0
    for path in sorted(root.rglob('*')):
        if path.name == 'MANIFEST.tsv':
            manifests.append(path)
        raw = path.suffix.lower()
        suffix = logical_suffix(path)
        if not (suffix in MOTION_SUFFIXES + SKELETON_SUFFIXES or raw in COMPRESSED_SUFFIXES) or not path.is_file():
            continue
        n_candidates += 1
        rel = path.relative_to(root)
        try:
            fmt = sniff(path)
        except MocapError as err:
            failed.append({'clip': rel.as_posix(), 'path': str(path), 'error': str(err)})
            continue
        if fmt is None:
            if suffix in MOTION_SUFFIXES + SKELETON_SUFFIXES:
                failed.append({'clip': rel.as_posix(), 'path': str(path),
                               'error': f'{path}: not a BVH, ASF, AMC or FBX file (its content matches none)'})
            continue
        if fmt == 'asf':
            skeletons.setdefault(path.parent, []).append(path)
        else:
            motions.append((path, fmt))
    if not n_candidates:
        raise MocapError(f'{root}: no .bvh, .amc or .fbx files found (compressed .xz/.gz ones included)')
    trials = _manifest_trials(manifests)
    out, ids = [], set()
    for path, fmt in motions:
        rel = path.relative_to(root)
        folder = rel.parent.as_posix() or '.'
        stem = logical_stem(path)
        clip_id = re.sub(r'[^A-Za-z0-9_.-]+', '_', (rel.parent / stem).as_posix().replace('/', '__'))
        if clip_id in ids:                       # the same take in two formats side by side
            clip_id = f'{clip_id}_{fmt}'
        asf = None
        if fmt == 'amc':
            try:
                asf = find_skeleton(path, root, skeletons)
            except MocapError as err:
                failed.append({'clip': clip_id, 'path': str(path), 'error': str(err)})
                continue
        ids.add(clip_id)
        m = re.match(r'^(\d+)_\d+', trials.get(path.resolve(), stem))
        subject = f'cmu{int(m.group(1))}' if m else folder
        out.append(Source(path, asf, clip_id, subject, subject if subject == folder else f'{folder}:{subject}', fmt))
    return out, failed


def activities(mocap_dir: str | Path) -> dict[str, str]:
    """Activity of each file that a ``MANIFEST.tsv`` under ``mocap_dir`` describes (its
    ``description`` column, e.g. ``dance - fold in from side``): resolved path -> the text before
    the first `` - `` (``dance``), lowercased. Files without a description are not in the map."""
    import csv
    out = {}
    root = Path(mocap_dir)
    if not root.is_dir():
        return out
    for manifest in sorted(root.rglob('MANIFEST.tsv')):
        try:
            with open(manifest, newline='') as f:
                for row in csv.DictReader(f, delimiter='\t'):
                    rel, text = row.get('staged_path') or row.get('path'), (row.get('description') or '').strip()
                    if rel and text:
                        out[str((manifest.parent / rel).resolve())] = text.split(' - ')[0].strip().lower()
        except (OSError, UnicodeDecodeError, csv.Error):
            continue
    return out


#: Coarse activity groups, first match of a keyword in the activity text.
ACTIVITY_GROUPS = (
    ('dance', ('dance', 'salsa', 'ballet', 'charleston', 'waltz', 'twist', 'pose')),
    ('martial arts', ('karate', 'kick', 'punch', 'box', 'empi', 'gedan', 'kata', 'fight', 'martial', 'jab',
                      'heian', 'mawashi', 'geri', 'oiduki', 'syutou', 'bassai')),
    ('acrobatics', ('cartwheel', 'flip', 'handstand', 'acrobat', 'somersault', 'summersult', 'roll', 'tumbl')),
    ('jumps', ('jump', 'hop', 'leap', 'skip')),
    ('floor and sitting', ('get up', 'sit', 'kneel', 'crawl', 'lie', 'laying', 'lay ', 'stand up', 'squat')),
    ('sports and play', ('basketball', 'football', 'soccer', 'golf', 'swing', 'playground', 'throw', 'catch',
                         'ball', 'climb', 'swim', 'stroke', 'balance', 'putt', 'motorcycle')),
    ('walk and run', ('walk', 'run', 'jog', 'march', 'navigate', 'step', 'stride', 'hobble', 'turn')),
    ('everyday and gestures', ('carry', 'clean', 'wash', 'drink', 'conversation', 'wait', 'look', 'stand',
                               'shak', 'bow', 'curtsey', 'comfort', 'quarrel', 'pull', 'wrench', 'reach',
                               'pick up', 'lean', 'stretch', 'range of motion', 'laugh', 'wave', 'traffic',
                               'nursery rhyme', 'vignette', 'vacation', 'lb')),
)


def activity_group(activity: str | None) -> str:
    """The coarse group (:data:`ACTIVITY_GROUPS`) of an activity text; 'unlabelled' for none,
    'other' when no keyword matches."""
    if not activity:
        return 'unlabelled'
    text = activity.lower()
    for group, words in ACTIVITY_GROUPS:
        if any(w in text for w in words):
            return group
    return 'other'


def _manifest_trials(manifests: list[Path]) -> dict[Path, str]:
    """CMU trial ids that manifests give to renamed files: every ``MANIFEST.tsv`` (found under the
    mocap folder) with a ``staged_path`` (or ``path``) column, relative to the manifest's folder,
    and a ``cmu_trial`` column (``60_01``), as in ``cmu_more``. Maps the file to its trial id."""
    import csv
    out = {}
    for manifest in manifests:
        try:
            with open(manifest, newline='') as f:
                for row in csv.DictReader(f, delimiter='\t'):
                    rel, trial = row.get('staged_path') or row.get('path'), (row.get('cmu_trial') or '').strip()
                    if rel and re.match(r'^\d+_\d+$', trial):
                        out[(manifest.parent / rel).resolve()] = trial
        except (OSError, UnicodeDecodeError, csv.Error):
            continue
    return out


@functools.lru_cache(maxsize=2)
def _code_hash(modules: tuple[str, ...]) -> str:
    """Hash of the code of ``modules`` (globs relative to this package), so that the cache never
    serves stale results and changes elsewhere (or to comments) do not invalidate it."""
    here = Path(__file__).resolve().parent
    h = hashlib.sha256(CODE_VERSION.encode())
    for src in sorted({f for pattern in modules for f in here.glob(pattern)}):
        h.update(_code_of(src.read_text()).encode())
    return h.hexdigest()


def _code_of(source: str) -> str:
    """The code of a module without its comments and docstrings (they change no output)."""
    import ast
    tree = ast.parse(source)
    for node in ast.walk(tree):
        body = getattr(node, 'body', None)
        if (isinstance(body, list) and body and isinstance(body[0], ast.Expr)
                and isinstance(body[0].value, ast.Constant) and isinstance(body[0].value.value, str)):
            node.body = body[1:] or [ast.Pass()]
    return ast.dump(tree)


def _hash_files(*paths) -> str:
    h = hashlib.sha256(_code_hash(_READ_MODULES).encode())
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
    if src.format == 'amc':
        clip = read_asf_amc(src.skeleton, src.path)
    elif src.format == 'fbx':
        clip = read_fbx(src.path)
    else:
        clip = read_bvh(src.path)
    canon = to_canonical(clip, unit=unit, up=up)
    pos = resample(canon.positions, canon.fps, FPS)
    info = {'rig': canon.rig, 'unit': canon.unit, 'meters_per_unit': canon.meters_per_unit,
            'up_axis': canon.up_axis, 'height_m': canon.height_m, 'source_fps': canon.fps}
    return pos, info


def _canon_key(src: Source, unit: float | None, up: str | None) -> str:
    return _hash_files(src.path, src.skeleton) + (f'_u{unit:g}' if unit else '') + (f'_{up}' if up else '')


def _read_job(src: Source, unit: float | None, up: str | None, cache_dir: Path):
    """Worker: canonical positions of one source, from the cache or read now.
    Returns (positions, info) or an error string."""
    try:
        key = _canon_key(src, unit, up)
        cache = cache_dir / f'canon_{key}.npz'
        if cache.exists():
            z = np.load(cache, allow_pickle=False)
            pos, info = z['positions'], json.loads(str(z['info']))
        else:
            with np.errstate(all='ignore'), warnings.catch_warnings():
                warnings.simplefilter('ignore')
                pos, info = load_canonical(src, unit, up)
            np.savez_compressed(cache, positions=pos, info=json.dumps(info))
        if len(pos) < 2:
            return f'{src.path}: fewer than 2 frames at {FPS:g} fps ({len(pos)})'
        return pos, info
    except (MocapError, ValueError, OSError) as err:
        return str(err)
    except Exception as err:          # noqa: BLE001  (one file never stops the batch)
        return f'{src.path}: {type(err).__name__}: {err}'


_SOLVERS: dict[str, Retargeter] = {}


def _retarget_job(src: Source, pos: np.ndarray, info: dict, hum, safe: str, ik: IKConfig,
                  clip_path: Path, cache: Path):
    """Worker: retarget one clip onto its body and write the clip file; the report entry or an error."""
    try:
        solver = _SOLVERS.get(safe)
        if solver is None or solver.humanoid.mjcf != hum.mjcf:
            solver = _SOLVERS[safe] = Retargeter(hum, ik)
        with np.errstate(all='ignore'), warnings.catch_warnings():
            warnings.simplefilter('ignore')
            res = solver.retarget(pos, FPS)
        if not (np.all(np.isfinite(res.qpos)) and np.all(np.isfinite(res.error))):
            return f'{src.path}: retargeting diverged (NaN joint angles)'
        np.savez_compressed(
            clip_path, qpos=res.qpos.astype(np.float32), joints=res.joints.astype(np.float32),
            rotations_6d=res.rotations_6d.astype(np.float32), root=res.qpos[:, :7].astype(np.float32),
            contacts=res.contacts, sole_height=res.sole_height.astype(np.float32),
            targets=res.targets.astype(np.float32),
            fps=FPS, subject=src.subject, split=split_of(src.subject), body=safe, source=str(src.path),
            qpos_names=np.array(hum.qpos_names()))
        err = res.error * 1000.0
        entry = {'clip': src.clip_id, 'path': str(src.path), 'format': src.format, 'subject': src.subject,
                 'body': safe, 'rig': info['rig'], 'unit': info['unit'], 'up_axis': info['up_axis'],
                 'source_fps': round(info['source_fps'], 3), 'frames': int(len(pos)),
                 'duration_s': round((len(pos) - 1) / FPS, 2),
                 'error_mean_mm': round(float(err.mean()), 2), 'error_max_mm': round(float(err.max()), 1),
                 'contact_ratio': [round(float(x), 3) for x in res.contacts.mean(axis=0)],
                 'floor_shift_m': round(res.floor_shift, 4), 'below_floor': round(res.below_floor, 3),
                 'floor_slope': [round(res.floor_plane[1], 4), round(res.floor_plane[2], 4)]}
        cache.write_text(json.dumps(entry))
        return entry
    except Exception as err:          # noqa: BLE001
        return f'{src.path}: retargeting failed: {type(err).__name__}: {err}'


def _parallel(fn, jobs: list[tuple], workers: int, bar):
    """Yield (job index, result) as jobs finish in ``workers`` processes (inline for 1). A job whose
    worker process dies (a crash in a native reader) yields None; the others go on."""
    if workers <= 1 or len(jobs) <= 1:
        for i, job in enumerate(jobs):
            yield i, fn(*job)
            bar.update(1)
        return
    from concurrent.futures import ProcessPoolExecutor, as_completed
    from concurrent.futures.process import BrokenProcessPool
    pending = list(range(len(jobs)))
    while pending:
        with ProcessPoolExecutor(workers) as pool:
            futures = {pool.submit(fn, *jobs[i]): i for i in pending}
            try:
                for fut in as_completed(futures):
                    i = futures[fut]
                    result = fut.result()
                    pending.remove(i)
                    bar.update(1)
                    yield i, result
            except BrokenProcessPool:
                pass
        if pending and workers == 1:           # in order, one at a time: the first pending one died
            yield pending.pop(0), None
            bar.update(1)
        workers = 1 if pending else workers


def _default_workers() -> int:
    return max(1, min(8, os.cpu_count() or 1))


def build(mocap_dir: str | Path, out_dir: str | Path, progress: bool = True,
          ik: IKConfig = IKConfig(), only: list[str] | None = None,
          unit: float | None = None, up: str | None = None, workers: int | None = None,
          log=None, max_error_mm: float = MAX_ERROR_MM) -> dict:
    """Build the dataset; returns the report (also written to ``<out>/index.json``).

    ``unit`` (metres per file unit) and ``up`` ('+y', ...) apply to every file when given.
    ``workers`` processes read and retarget (default: one per CPU, at most 8). A file that cannot
    be used is skipped with its reason (``report['failed']``, and one line to ``log`` when given).
    A clip whose mean retargeting error exceeds ``max_error_mm`` is one the humanoid could not
    follow (poses outside its joint ranges, e.g. crawling); it is skipped the same way, with its
    error (0 keeps every clip)."""
    from tqdm import tqdm
    t0 = time.monotonic()
    workers = _default_workers() if workers is None else max(1, int(workers))
    out = Path(out_dir)
    for sub in ('clips', 'bodies', 'cache'):
        (out / sub).mkdir(parents=True, exist_ok=True)
    sources, failed = discover(mocap_dir)
    if only:
        sources = [s for s in sources if any(o in s.clip_id for o in only)]
        failed = [f for f in failed if any(o in f['clip'] or o in f['path'] for o in only)]
    report = {'mocap': str(mocap_dir), 'fps': FPS, 'code_version': CODE_VERSION, 'clips': [], 'failed': failed,
              'bodies': {}, 'workers': workers}

    def fail(src_or_id, path, error):
        report['failed'].append({'clip': src_or_id, 'path': str(path), 'error': error})
        if log:
            log(f'skipped {path}: {error}')
    if log:
        for f in failed:
            log(f'skipped {f["path"]}: {f["error"]}')

    # 1. read and map every clip (cached by file hash)
    canon: dict[str, tuple] = {}
    with tqdm(total=len(sources), desc='read mocap', unit='file', disable=not progress) as bar:
        jobs = [(src, unit, up, out / 'cache') for src in sources]
        for i, res in _parallel(_read_job, jobs, workers, bar):
            src = sources[i]
            if res is None:
                fail(src.clip_id, src.path, f'{src.path}: the reader crashed on this file')
            elif isinstance(res, str):
                fail(src.clip_id, src.path, res)
            else:
                canon[src.clip_id] = (src, *res)

    # 2. one body per subject, folder and skeleton (bone lengths to the centimetre: files of one
    #    subject can come with different skeletons, e.g. one take converted by two tools)
    groups: dict[str, list] = {}
    for clip_id in sorted(canon):
        item = canon[clip_id]
        groups.setdefault(_body_key(item[0], item[1]), []).append(item)
    bodies, body_of = {}, {}
    for body_id, items in groups.items():
        height = float(np.median([it[2]['height_m'] for it in items]))
        dims = BodyDims.fit(np.concatenate([it[1] for it in items]), height)
        hum = build_humanoid(dims, name=re.sub(r'[^A-Za-z0-9_]+', '_', body_id))
        safe = re.sub(r'[^A-Za-z0-9_.-]+', '_', body_id)
        (out / 'bodies' / f'{safe}.xml').write_text(hum.mjcf)
        (out / 'bodies' / f'{safe}.urdf').write_text(hum.urdf)
        (out / 'bodies' / f'{safe}.json').write_text(body_to_json(dims))
        for it in items:
            body_of[it[0].clip_id] = body_id
        bodies[body_id] = (hum, safe, hashlib.sha256(hum.mjcf.encode()).hexdigest()[:12])
        report['bodies'][safe] = {'subject': items[0][0].subject, 'height_m': round(dims.height, 3),
                                  'mass_kg': round(dims.mass, 1), 'clips': len(items)}

    # 3. retarget (cached by clip hash and body); the longest clips first, so workers finish together
    entries, jobs, todo = {}, [], []
    for clip_id in sorted(canon, key=lambda c: -len(canon[c][1])):
        src, pos, info = canon[clip_id]
        hum, safe, body_hash = bodies[body_of[clip_id]]
        path = out / 'clips' / f'{clip_id}.npz'
        ik_key = hashlib.sha256(_code_hash(_RETARGET_MODULES).encode() + repr(ik).encode()
                                + np.ascontiguousarray(pos).tobytes()).hexdigest()[:20]
        cache = out / 'cache' / f'ik_{ik_key}_{body_hash}.json'
        if cache.exists() and path.exists():
            entries[clip_id] = json.loads(cache.read_text())
        else:
            jobs.append((src, pos, info, hum, safe, ik, path, cache))
            todo.append(src)
    with tqdm(total=len(jobs), desc='retarget', unit='clip', disable=not progress) as bar:
        for i, res in _parallel(_retarget_job, jobs, workers, bar):
            src = todo[i]
            if isinstance(res, dict):
                entries[src.clip_id] = res
            else:
                fail(src.clip_id, src.path, res or f'{src.path}: the retargeting worker crashed')
    for clip_id in sorted(entries):
        entry = entries[clip_id]
        if max_error_mm and entry['error_mean_mm'] > max_error_mm:
            fail(clip_id, entry['path'], f'{entry["path"]}: retargeting error {entry["error_mean_mm"]:.1f} mm '
                 f'per joint on average (more than {max_error_mm:g} mm): the humanoid cannot follow this '
                 f'capture (poses outside its joint ranges); not used')
            continue
        entry['split'] = split_of(entry['subject'])        # the rules may change without a rebuild
        report['clips'].append(entry)
    report['failed'].sort(key=lambda f: f['path'])
    report['splits'] = {s: sorted({c['subject'] for c in report['clips'] if c['split'] == s}) for s in SPLITS}
    report['frames'] = {s: int(sum(c['frames'] for c in report['clips'] if c['split'] == s)) for s in SPLITS}
    report['hours'] = {s: round(report['frames'][s] / FPS / 3600.0, 4) for s in SPLITS}
    report['built'], report['n_failed'] = len(report['clips']), len(report['failed'])
    report['max_error_mm'] = max_error_mm
    report['seconds'] = round(time.monotonic() - t0, 1)
    (out / 'index.json').write_text(json.dumps(report, indent=1))
    return report


def error_summary(report: dict) -> dict:
    """Distribution of the clips' mean retargeting error (mm): median, p95, max and the worst clips."""
    clips = sorted(report['clips'], key=lambda c: -c['error_mean_mm'])
    means = np.array([c['error_mean_mm'] for c in clips])
    if not len(means):
        return {}
    return {'clips': len(means), 'median_mm': round(float(np.median(means)), 2),
            'p95_mm': round(float(np.percentile(means, 95)), 2), 'max_mm': round(float(means.max()), 2),
            'over_20mm': [c['clip'] for c in clips if c['error_mean_mm'] > 20.0],
            'worst': [(c['clip'], c['error_mean_mm']) for c in clips[:5]]}


def format_report(report: dict, clips: bool = True) -> str:
    """A table of the clips (when ``clips``), the failures and a summary for the terminal."""
    rows = []
    if clips:
        rows.append(f'{"clip":<62} {"split":<6} {"rig":<22} {"frames":>6} {"dur s":>6} {"mean mm":>8} {"max mm":>7}')
        for c in report['clips']:
            rows.append(f'{c["clip"][-62:]:<62} {c["split"]:<6} {c["rig"]:<22} {c["frames"]:>6} '
                        f'{c["duration_s"]:>6.1f} {c["error_mean_mm"]:>8.1f} {c["error_max_mm"]:>7.1f}')
    for f in report['failed']:
        rows.append(f'FAILED {f["clip"]}: {f["error"]}')
    if report['clips']:
        e = error_summary(report)
        rows.append(f'{len(report["clips"])} clips, {sum(report["frames"].values())} frames at {report["fps"]:g} fps; '
                    f'mean retargeting error per clip: median {e["median_mm"]:.1f} mm, p95 {e["p95_mm"]:.1f}, '
                    f'max {e["max_mm"]:.1f} mm')
        rows.append('worst clips: ' + ', '.join(f'{c} {m:.1f} mm' for c, m in e['worst']))
        uneven = [c for c in report['clips'] if c.get('below_floor', 0.0) >= UNEVEN_FLOOR]
        if uneven:
            rows.append(f'{len(uneven)} clips where still feet stand below the floor in at least '
                        f'{UNEVEN_FLOOR:.0%} of the frames (terrain, steps: those frames are no floor contact): '
                        + ', '.join(f'{c["clip"]} {c["below_floor"]:.0%}' for c in uneven[:8])
                        + (' ...' if len(uneven) > 8 else ''))
        rows.append('per split: ' + '; '.join(
            f'{s} {report["hours"][s]:.2f} h, {len(report["splits"][s])} subjects' for s in SPLITS))
    rows.append(f'built {report["built"]}, failed {report["n_failed"]} in {report["seconds"]:.0f} s '
                f'({report["workers"]} workers)')
    return '\n'.join(rows)


def load_clip(path: str | Path) -> dict:
    """A built clip as a dict of arrays (and strings)."""
    z = np.load(path, allow_pickle=False)
    return {k: (z[k].item() if z[k].ndim == 0 else z[k]) for k in z.files}
