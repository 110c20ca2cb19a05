"""`physguide eval`: the paper's ablation on held-out clips (ROS-free; onnxruntime and mujoco).

Each clip of the chosen split (or of any folder of BVH / ASF-AMC files, built first) is seen
through a seeded random camera (``cameras``: users' cameras of every kind by default, or one
kind, :func:`~physguide_physics.synth.camera_sampler`) with the detector-error model; the streaming estimator
(:class:`.sampling.SlidingWindowEstimator`) runs on those detections with each row's settings,
the camera pose known (as the estimator node gets it from parameters or TF) and the subject's
humanoid (its built body: shape known) for kinematics and tracking. Identical tracker settings
for every row (:class:`~physguide_physics.tracker.TrackerConfig` defaults: residual root force
at most 0.3 m g, so the character cannot hold itself in the air).
Identical estimator settings for every row too (the :class:`.sampling.EstimatorConfig` defaults,
which are the node's: window, stride, look-ahead, and the smoothing of each final window across
the committed frames), except where a row's name says otherwise.

Metrics (mm unless stated; :mod:`physguide_physics.metrics`): MPJPE after pelvis alignment,
PA-MPJPE, root position error, e_s and sigma_s, acceleration error, foot skating (feet in
ground-truth contact), mean ground penetration, floating (lowest point above the floor in
frames with a ground-truth contact), the gait's stance ankle height error (ankle joints'
height against the ground truth's while its foot is in contact), success rate (frames the tracker followed; rows without
physics: n/a), and frames per second of the estimator (one process, wall time per frame, all
frames). Frames without a pose (the person out of the camera's view, status ``no_person``) are
counted (``frames_without_pose``) and left out of every metric (see :func:`clip_metrics`).
Per-clip values are averaged weighted by the frames with a pose, over the split and per
activity group (:func:`~physguide_physics.dataset.activity_group` of the clip's manifest
description).
"""

from __future__ import annotations

import json
import time
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

from physguide_physics import metrics
from physguide_physics.skeleton import FEET

from .sampling import EstimatorConfig, LocalTracker, SlidingWindowEstimator

ANKLES = FEET[:2]
METRICS = ('mpjpe', 'pa_mpjpe', 'root_error', 'e_s', 'sigma_s', 'accel_error', 'foot_skating', 'penetration',
           'floating', 'stance_ankle')


#: The 12 COCO-17 body keypoints (shoulders, elbows, wrists, hips, knees, ankles) of the posture
#: columns that every row shares with the detector's own 3D.
BODY12 = list(range(5, 17))
HIPS = [11, 12]
#: Name of the row that scores the detector's 3D keypoints themselves (no estimator).
DETECTOR_3D = 'detector 3D (its own keypoints, no estimator)'
#: Name of the row that tracks the ground truth itself: what the tracker alone makes of the raw
#: truth (the estimator grounds and levels its windows before tracking them, so on a clip whose
#: raw truth the character cannot follow an estimate can do better).
TRUTH_TRACKED = 'ground truth + tracking (no estimator)'


@dataclass(frozen=True)
class Row:
    name: str
    config: EstimatorConfig
    three_d: bool = False      #: the estimator also gets the detector's 3D keypoints
    detector: bool = False     #: no estimator: the detector's 3D keypoints are the row's output
    truth: bool = False        #: no estimator: the tracker follows the ground truth itself


def ablation_rows(best_s: int = 1, base: EstimatorConfig = EstimatorConfig()) -> list[Row]:
    """The paper's ablation rows (Tables 3 and 4), on our streaming estimator."""
    def sampler(steps, guided, gradient=True, sample=True, start=1.0):
        # the row's chain; the base's other sampler settings (mirror) kept
        return replace(base.sampler, steps=steps, guided=guided, gradient=gradient, sample=sample, start=start)

    def cfg(physics, steps, guided, gradient=True):
        return replace(base, physics=physics, sampler=sampler(steps, guided, gradient))
    rows = [Row('encoder sample', cfg(False, 0, 0)),
            Row('encoder + tracking (post-processing)', cfg(True, 0, 0)),
            Row('encoder + denoise T=5, no physics', cfg(False, 5, 0)),
            Row('encoder + denoise T=5 + tracking (post)', cfg(True, 5, 0))]
    rows += [Row(f'physics-guided s={s} T=5', cfg(True, 5, s)) for s in (1, 2, 3, 5)]
    rows.append(Row(f'guided s={best_s} T=5, no gradient (tracked motion only)', cfg(True, 5, best_s, False)))
    rows += [Row(f'physics-guided s={min(best_s, T)} T={T}', cfg(True, T, min(best_s, T))) for T in (3, 7, 10)]
    rows.append(Row(f'physics-guided s={best_s} T=5, no smoothing',
                    replace(cfg(True, 5, best_s), smooth=0.0, smooth_root=0.0)))
    from_mean = replace(base, physics=True, sampler=sampler(5, best_s, sample=False))
    rows.append(Row(f'physics-guided s={best_s} T=5 from the encoder mean', from_mean))
    rows += [Row(f'physics-guided s={best_s} T=5 from {start:g} of the noise', replace(
        base, physics=True, sampler=sampler(5, best_s, start=start))) for start in (0.5, 0.25, 0.1)]
    rows.append(Row(DETECTOR_3D, base, detector=True))
    rows.append(Row(TRUTH_TRACKED, replace(base, physics=True), truth=True))
    rows.append(Row(f'physics-guided s={best_s} T=5, with the detector\'s 3D', cfg(True, 5, best_s), three_d=True))
    no_blend = cfg(True, 5, best_s)
    rows.append(Row(f'physics-guided s={best_s} T=5, the detector\'s 3D in the encoder only (not blended)',
                    replace(no_blend, fusion=replace(no_blend.fusion, weight=0.0)), three_d=True))
    rows.append(Row(f'physics-guided s={best_s} T=5 from the encoder mean, with the detector\'s 3D', from_mean,
                    three_d=True))
    rows.append(Row('encoder sample, with the detector\'s 3D', cfg(False, 0, 0), three_d=True))
    rows.append(Row('encoder sample + tracking (post), with the detector\'s 3D', cfg(True, 0, 0), three_d=True))
    mean_tracked = replace(base, physics=True, sampler=sampler(0, 0, sample=False))
    rows.append(Row('encoder mean + tracking (post), with the detector\'s 3D', mean_tracked, three_d=True))
    rows.append(Row('encoder mean (not a sample) + tracking (post-processing)', mean_tracked))
    return rows


def _clip_job(args):
    """Worker: every row on one clip; returns per-row metric inputs."""
    clip_path, body_json, rows, seed, models_dir, cameras, fps, tracker_config = args
    from physguide_physics.dataset import load_clip
    from physguide_physics.synth import DetectorErrorModel, Landmark3DErrorModel, camera_sampler, observe, observe_3d
    from physguide_physics.tracker import Tracker, TrackerConfig

    from .motion import Kinematics
    from .runtime import DEFAULT_MODELS, MotionModels
    from .training import subject_humanoid
    models = MotionModels(models_dir or DEFAULT_MODELS)
    clip = load_clip(clip_path)
    hum = subject_humanoid(body_json)
    kin = Kinematics(hum)
    gt_q = native_q = clip['qpos'].astype(np.float64)
    contacts = clip['contacts']
    rate = float(clip.get('fps', 30.0))
    at_camera = None
    if fps != rate:
        # the camera at another frame rate: the truth at its frame times (between the 30 fps frames)
        from .resample import interpolate_qpos
        t = np.arange(0.0, (len(gt_q) - 1) / rate + 1e-9, 1.0 / fps) * rate
        lo = np.minimum(np.floor(t).astype(int), len(gt_q) - 1)
        hi = np.minimum(lo + 1, len(gt_q) - 1)
        nearest = np.minimum(np.round(t).astype(int), len(gt_q) - 1)     # the 30 fps frame nearest each
        at_camera = lambda q: np.array([interpolate_qpos(q[a], q[b], float(w))  # noqa: E731
                                        for a, b, w in zip(lo, hi, t - lo)])
        gt_q = at_camera(native_q)
        contacts = contacts[nearest]
    gt_joints, gt_coco, _ = kin(gt_q, lowest=True)

    rng = np.random.default_rng(seed)
    height = float(json.loads(Path(body_json).read_text())['height'])
    sampler = camera_sampler(cameras)
    kind = sampler.sample_kind(rng) if hasattr(sampler, 'sample_kind') else cameras
    kw = {'kind': kind} if hasattr(sampler, 'sample_kind') else {}
    camera = sampler.sample(rng, gt_q[0, :3], person_height=height, **kw)
    obs = observe(gt_coco, camera, rng, DetectorErrorModel())
    # the detector's 3D keypoints, from a generator of their own (the 2D detections and cameras stay
    # those of the same seed without them)
    landmarks = observe_3d(gt_coco, camera, np.random.default_rng([seed, 3]), Landmark3DErrorModel(), fps=fps)
    # the detector's 3D goes as far as its 2D: none in frames without a detection
    in_view = ~(np.isnan(obs.keypoints[..., 2]).all(axis=1) | obs.dropped)
    landmarks[~in_view] = np.nan
    tracker = Tracker(hum, tracker_config or TrackerConfig())
    out = {}
    for row in rows:
        if row.truth:
            # the tracker (the estimator's settings, at the networks' rate) follows the truth itself,
            # scored on the frames the camera sees the person in
            t0 = time.perf_counter()
            tracker.reset()
            res = tracker.simulate(native_q, commit=len(native_q))
            sim_q, ok = res.qpos, np.asarray(res.success, bool)
            if at_camera is not None:
                sim_q = at_camera(sim_q)
                ok = ok[nearest]
            joints, coco, lowest = kin(sim_q, lowest=True)
            out[row.name] = {'joints': joints, 'coco': coco, 'lowest': lowest, 'have': in_view, 'success': ok,
                             'wall': time.perf_counter() - t0}
            continue
        if row.detector:
            have = np.isfinite(landmarks[:, 0, 0])
            out[row.name] = {'joints': None, 'coco': landmarks[..., :3], 'have': have, 'wall': 0.0,
                             'success': np.zeros(len(have), bool)}
            continue
        lm = landmarks if row.three_d else None
        est = SlidingWindowEstimator(models, hum, camera, row.config, LocalTracker(tracker), seed=seed)
        est.reset()
        if fps != rate:                       # input at the camera's rate, resampled to the networks'
            from .resample import ResampledEstimator
            est = ResampledEstimator(est, rate=rate)
            push = lambda f: est.push(int(round(f * 1e9 / fps)), obs.keypoints[f], f,  # noqa: E731
                                      None if lm is None else lm[f])
        else:
            push = lambda f: est.push(f, obs.keypoints[f], None if lm is None else lm[f])  # noqa: E731
        t0 = time.perf_counter()
        frames = []
        for f in range(len(gt_q)):
            frames += push(f)
        frames += est.flush()
        wall = time.perf_counter() - t0
        fallbacks = getattr(est, 'estimator', est).fallbacks
        frames.sort(key=lambda fr: fr.stamp)
        assert [fr.stamp for fr in frames] == list(range(len(gt_q))), 'every input frame yields one output'
        have = np.array([fr.qpos is not None for fr in frames])
        q = np.array([fr.qpos if fr.qpos is not None else gt_q[i] for i, fr in enumerate(frames)])
        joints, coco, lowest = kin(q, lowest=True)
        out[row.name] = {'joints': joints, 'coco': coco, 'lowest': lowest, 'have': have,
                         'success': np.array([fr.success for fr in frames]), 'wall': wall, 'fallbacks': fallbacks}
    return {'clip': Path(clip_path).stem, 'gt_joints': gt_joints, 'gt_coco': gt_coco, 'contacts': contacts,
            'rows': out, 'fps': fps,
            'camera': {'kind': kind, 'width': camera.width, 'height': camera.height,
                       'fov_deg': float(np.degrees(2 * np.arctan(camera.width / (2 * camera.fx)))),
                       'camera_height_m': float(camera.position[2])}}


def _runs(mask: np.ndarray) -> list[tuple[int, int]]:
    """(start, stop) of the maximal runs of True in ``mask``."""
    m = np.concatenate([[False], np.asarray(mask, bool), [False]])
    edges = np.flatnonzero(m[1:] != m[:-1])
    return list(zip(edges[::2], edges[1::2]))


def _segment_metrics(joints, gt, lowest, contact) -> dict:
    rel = joints - joints[:, :1]
    grel = gt - gt[:, :1]
    feet_contact = np.repeat(contact, 2, axis=1)[:, [0, 2, 1, 3]]
    e_s, sigma_s = metrics.smoothness_error(joints, gt)
    return {'mpjpe': metrics.mpjpe(rel, grel), 'pa_mpjpe': metrics.pa_mpjpe(joints, gt),
            'root_error': float(np.linalg.norm(joints[:, 0] - gt[:, 0], axis=-1).mean() * 1000.0),
            'e_s': e_s, 'sigma_s': sigma_s, 'accel_error': metrics.acceleration_error(joints, gt),
            'foot_skating': metrics.foot_skating(joints[:, FEET], feet_contact),
            'penetration': metrics.ground_penetration(lowest), 'floating': metrics.floating(lowest, contact.any(axis=1)),
            'stance_ankle': metrics.stance_ankle_error(joints[:, ANKLES, 2], gt[:, ANKLES, 2], contact)}


def clip_metrics(joints, gt, lowest, contact, success=None, have=None) -> dict:
    """Metrics of one clip over the frames that have a pose (``have``; all when None).

    Frames without a pose (the person out of view: nothing to estimate) are left out of every
    metric, the success rate included; velocity and acceleration metrics are taken within runs
    of consecutive frames with a pose (runs of at least 3 frames) and averaged weighted by the
    runs' lengths. NaN when no run is long enough.
    """
    have = np.ones(len(joints), bool) if have is None else np.asarray(have, bool)
    runs = [(a, b) for a, b in _runs(have) if b - a >= 3]
    if runs:
        per = [_segment_metrics(joints[a:b], gt[a:b], lowest[a:b], contact[a:b]) for a, b in runs]
        w = np.array([b - a for a, b in runs], float)
        out = {}
        for k in per[0]:
            vals = np.array([p[k] for p in per])
            ok = np.isfinite(vals)
            out[k] = float(np.average(vals[ok], weights=w[ok])) if ok.any() else float('nan')
    else:
        out = {k: float('nan') for k in METRICS}
    out['success'] = (metrics.success_rate(np.asarray(success, bool)[have]) if success is not None and have.any()
                      else float('nan'))
    return out


def evaluate(data_dir: str | Path, split: str = 'test', rows: list[Row] | None = None, seed: int = 0,
             models_dir: str | Path | None = None, workers: int = 2, clips: list[str] | None = None,
             progress: bool = True, plots: str | Path | None = None, cameras: str = 'users',
             fps: float = 30.0, tracker: 'TrackerConfig | None' = None) -> dict:
    """Run the rows on the clips of ``split`` ('all' for every clip); returns the report.
    ``tracker``: the tracker's settings in every row (default ``TrackerConfig()``, the node's)."""
    from dataclasses import asdict
    from physguide_physics.tracker import TrackerConfig
    from physguide_physics.dataset import activities, activity_group
    from multiprocessing import get_context
    from tqdm import tqdm
    root = Path(data_dir)
    index = json.loads((root / 'index.json').read_text())
    entries = [c for c in index['clips'] if split == 'all' or c['split'] == split]
    if clips:
        entries = [c for c in entries if any(k in c['clip'] for k in clips)]
    if not entries:
        raise ValueError(f'no clips of split {split!r} in {root}')
    rows = rows or ablation_rows()
    jobs = [(str(root / 'clips' / f'{c["clip"]}.npz'), str(root / 'bodies' / f'{c["body"]}.json'), rows,
             seed + i, str(models_dir) if models_dir else None, cameras, float(fps), tracker)
            for i, c in enumerate(entries)]
    described = activities(index.get('mocap', ''))
    group_of = {c['clip']: activity_group(described.get(str(Path(c['path']).resolve()))) for c in entries}
    t0 = time.time()
    results = []
    with get_context('fork').Pool(max(1, workers)) as pool:
        for res in tqdm(pool.imap_unordered(_clip_job, jobs), total=len(jobs), desc='eval', unit='clip',
                        disable=not progress):
            results.append(res)
    results.sort(key=lambda r: r['clip'])
    # each clip's metrics once per row; the table, the activities, the camera kinds and per_clip combine them
    figures = {r['clip']: {row.name: _clip_figures(r, row) for row in rows} for r in results}

    def combined(part, row):
        return _aggregate([figures[r['clip']][row.name] for r in part])
    table = [dict(combined(results, row), row=row.name, physics=row.config.physics and not row.detector,
                  steps=row.config.sampler.steps, guided=row.config.sampler.guided,
                  gradient=row.config.sampler.gradient) for row in rows]
    by_activity = {}
    for group in sorted(set(group_of.values())):
        part = [r for r in results if group_of[r['clip']] == group]
        by_activity[group] = {'clips': len(part), 'rows': {row.name: combined(part, row) for row in rows}}
    by_camera = {}
    for kind in sorted({r['camera']['kind'] for r in results}):
        part = [r for r in results if r['camera']['kind'] == kind]
        by_camera[kind] = {'clips': len(part), 'rows': {row.name: combined(part, row) for row in rows}}
    # every clip's own figures, to find the clips a row does badly on
    per_clip = {r['clip']: {row.name: combined([r], row) for row in rows} for r in results}
    report = {'split': split, 'clips': [r['clip'] for r in results], 'seed': seed, 'cameras': cameras, 'fps': fps,
              'rows': table, 'per_clip': per_clip, 'activities': by_activity, 'activity_of': group_of,
              'camera_kinds': by_camera,
              'camera_of': {r['clip']: r['camera'] for r in results},
              'estimator': {'window': rows[0].config.window, 'stride': rows[0].config.stride,
                            'lookahead': rows[0].config.lookahead, 'min_frames': rows[0].config.min_frames,
                            'smooth': rows[0].config.smooth, 'smooth_root': rows[0].config.smooth_root,
                            'min_keypoints': rows[0].config.min_keypoints, 'ground': rows[0].config.ground,
                            'ground_quantile': rows[0].config.ground_quantile,
                            'level_feet': rows[0].config.level_feet, 'ground_band': rows[0].config.ground_band,
                            'mirror': rows[0].config.sampler.mirror, 'fallback': rows[0].config.fallback},
              'tracker': asdict(tracker or TrackerConfig()),
              'seconds': round(time.time() - t0, 1)}
    if plots:
        draw_plots(results, rows, Path(plots))
        report['plots'] = str(plots)
    return report


def body12_metrics(coco: np.ndarray, gt_coco: np.ndarray, have: np.ndarray) -> dict:
    """Posture errors (mm) on the 12 body keypoints (:data:`BODY12`) of the frames in ``have``,
    the same for every row and for the detector's own 3D: ``pa12`` (similarity-aligned) and
    ``mpjpe12`` (hip centre on hip centre, then rotated onto the truth)."""
    have = np.asarray(have, bool)
    if not have.any():
        return {'pa12': float('nan'), 'mpjpe12': float('nan')}
    p, g = np.asarray(coco)[have], np.asarray(gt_coco)[have]
    return {'pa12': metrics.pa_mpjpe(p[:, BODY12], g[:, BODY12]),
            'mpjpe12': metrics.root_rotation_aligned_mpjpe(p[:, BODY12], g[:, BODY12], p[:, HIPS].mean(axis=1),
                                                           g[:, HIPS].mean(axis=1))}


def _clip_figures(result: dict, row: Row) -> dict:
    """One row's metrics on one clip (``result`` of :func:`_clip_job`), with its weight (frames
    with a pose), frames and wall time, for :func:`_aggregate`."""
    o = result['rows'][row.name]
    if o['joints'] is None:
        m = {k: float('nan') for k in METRICS + ('success',)}
    else:
        m = clip_metrics(o['joints'], result['gt_joints'], o['lowest'], result['contacts'],
                         o['success'] if row.config.physics else None, o['have'])
    return {'metrics': m | body12_metrics(o['coco'], result['gt_coco'], o['have']),
            'weight': int(o['have'].sum()), 'wall': o['wall'], 'frames': len(o['have']),
            'fallbacks': o.get('fallbacks', 0)}


def _aggregate(figures: list[dict]) -> dict:
    """One row's metrics over clips (their :func:`_clip_figures`), weighted by their frames with a pose."""
    w = np.asarray([f['weight'] for f in figures], float)
    wall = sum(f['wall'] for f in figures)
    total = sum(f['frames'] for f in figures)
    agg = {}
    for k in figures[0]['metrics']:
        vals = np.array([f['metrics'][k] for f in figures])
        ok = np.isfinite(vals) & (w > 0)
        agg[k] = float(np.average(vals[ok], weights=w[ok])) if ok.any() else float('nan')
    agg.update({'frames': total, 'frames_with_pose': int(w.sum()), 'frames_without_pose': total - int(w.sum()),
                'fps': float(total / wall) if wall > 0 else float('nan'),
                # frames the tracker committed from the encoder mean's window (EstimatorConfig.fallback)
                'fallback_frames': int(sum(f['fallbacks'] for f in figures))})
    return agg


def format_activities(report: dict, key: str = 'activities', label: str = 'activity') -> str:
    """PA-MPJPE (mm) and success per activity group (or per camera kind: ``key`` 'camera_kinds'),
    one column per row."""
    names = [r['row'] for r in report['rows']]
    head = f'{label:<24}{"clips":>6}{"frames":>8}' + ''.join(f'{f"({i + 1})":>16}' for i in range(len(names)))
    lines = [head, '-' * len(head)]
    for group, part in report.get(key, {}).items():
        first = part['rows'][names[0]]
        cells = []
        for r in report['rows']:
            m = part['rows'][r['row']]
            cell = f'{m["pa_mpjpe"]:.1f}' if np.isfinite(m['pa_mpjpe']) else f'{m["pa12"]:.1f}*'
            if r['physics'] and np.isfinite(m['success']):
                cell += f' {100 * m["success"]:5.1f}%'
            cells.append(f'{cell:>16}')
        lines.append(f'{group[:24]:<24}{part["clips"]:>6}{first["frames_with_pose"]:>8}' + ''.join(cells))
    lines += [f'({i + 1}) {n}' for i, n in enumerate(names)]
    lines.append(f'PA-MPJPE in mm (and success for rows with physics), per {label} of the clips; '
                 '*: on the 12 body keypoints (PA-12), for the detector\'s own 3D')
    return '\n'.join(lines)


def format_table(report: dict) -> str:
    cols = [('MPJPE', 'mpjpe'), ('PA-MPJPE', 'pa_mpjpe'), ('PA-12', 'pa12'), ('MPJPE-12', 'mpjpe12'), ('root', 'root_error'), ('e_s', 'e_s'),
            ('sig_s', 'sigma_s'), ('accel', 'accel_error'), ('skate', 'foot_skating'),
            ('pen', 'penetration'), ('float', 'floating'), ('stance', 'stance_ankle'), ('success', 'success'),
            ('fps', 'fps')]
    head = f'{"row":<52}' + ''.join(f'{c:>9}' for c, _ in cols)
    lines = [head, '-' * len(head)]
    for r in report['rows']:
        vals = []
        for c, k in cols:
            v = r[k]
            if k == 'success':
                vals.append(f'{"n/a":>9}' if not r['physics'] else f'{100 * v:>8.1f}%')
            else:
                vals.append(f'{v:>9.1f}')
        lines.append(f'{r["row"][:52]:<52}' + ''.join(vals))
    r0 = report['rows'][0]
    lines.append(f'{len(report["clips"])} clips, {r0["frames"]} frames ({r0["frames_without_pose"]} without a pose in '
                 f'the first row: out of view, left out of every metric); lengths in mm '
                 f'(e_s, skating: mm/frame; accel: mm/frame^2); MPJPE pelvis-aligned; PA-12 and MPJPE-12: the 12 '
                 f'body keypoints, similarity-aligned and hip centre + rotation aligned (the only columns of '
                 f'the detector-3D row); stance: ankle height '
                 f'error during the ground truth\'s stance; fps per process; cameras: {report.get("cameras", "users")}, '
                 f'input at {report.get("fps", 30.0):g} fps')
    return '\n'.join(lines)


def draw_plots(results: list, rows: list[Row], out: Path) -> None:
    """Per clip: foot heights with ground-truth contacts, and joint error over time, per row."""
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt
    out.mkdir(parents=True, exist_ok=True)
    guided = [r for r in rows if r.config.physics and r.config.sampler.guided > 0]
    show = [r for r in rows if r.name in ('encoder sample', 'encoder + tracking (post-processing)')] + guided[:1]
    for res in results:
        gt, contact = res['gt_joints'], res['contacts']
        fig, axes = plt.subplots(3, 1, figsize=(10, 8), sharex=True)
        t = np.arange(len(gt)) / 30.0
        for side, ax in zip((0, 1), axes[:2]):
            foot = FEET[side]
            ax.plot(t, gt[:, foot, 2], 'k-', lw=1.5, label='ground truth')
            for row in show:
                ax.plot(t, res['rows'][row.name]['joints'][:, foot, 2], lw=1, label=row.name)
            ax.fill_between(t, 0, 0.02, where=contact[:, side], color='tab:green', alpha=0.3, step='mid',
                            label='GT contact')
            ax.axhline(0, color='gray', lw=0.5)
            ax.set_ylabel(f'{"left" if side == 0 else "right"} ankle z (m)')
        for row in show:
            j = res['rows'][row.name]['joints']
            err = np.linalg.norm((j - j[:, :1]) - (gt - gt[:, :1]), axis=-1).mean(axis=1) * 1000
            axes[2].plot(t, err, lw=1, label=row.name)
        axes[2].set_ylabel('joint error (mm, pelvis-aligned)')
        axes[2].set_xlabel('time (s)')
        axes[0].legend(fontsize=7, loc='upper right')
        axes[0].set_title(res['clip'])
        fig.tight_layout()
        fig.savefig(out / f'{res["clip"]}.png', dpi=90)
        plt.close(fig)
