"""``physguide bench tracker``: the physics tracker on the test split, clean and perturbed (ROS-free).

For every test-split clip of a built data set, the reference (the retargeted qpos) is
tracked as it is and perturbed the way a kinematic estimator errs:

* ``angle_noise``: Gaussian noise of 0.05 rad on every hinge, smoothed over 5 frames;
* ``jitter``: independent per-frame noise, 0.03 rad on hinges and 1 cm on the root;
* ``height+5``, ``height-5``, ``height+10``, ``height-10``: the root raised or lowered (cm);
* ``foot_sliding``: the root drifts 0.3 m/s sideways, so planted feet slide.

Per condition, for the reference and for the simulated motion: success rate, tracking error
(mean joint distance to the clean motion, mm), foot skating (mm/frame, feet in contact:
labels for the reference, simulated contacts for the simulation), ground penetration (mm,
mean over frames below the floor) and its maximum, floating (mm, lowest point while in
contact); each is a frame-weighted mean over the clips, except the maximum penetration, which
is the deepest over all clips. Speed: simulated seconds per wall second, and the tracker's wall time over the
wall time of raw ``mj_step`` for the same number of steps, on the same model.
All seeded (seed 0); run it with one BLAS thread (``make bench`` does) for one-core figures.
"""

from __future__ import annotations

import json
import time
from pathlib import Path

import numpy as np

from . import metrics
from .dataset import load_clip
from .body import body_from_json
from .humanoid import build_humanoid
from .skeleton import FEET, JOINTS
from .tracker import Tracker, TrackerConfig

CONDITIONS = ('clean', 'angle_noise', 'jitter', 'height+5', 'height-5', 'height+10', 'height-10',
              'foot_sliding')


def perturb(ref: np.ndarray, condition: str, rng: np.random.Generator, fps: float = 30.0) -> np.ndarray:
    """A perturbed copy of (N, nq) reference qpos (see the module docstring)."""
    out = ref.copy()
    n = len(ref)
    if condition == 'clean':
        return out
    if condition == 'angle_noise':
        noise = rng.normal(0, 0.05, (n + 4, ref.shape[1] - 7))
        kernel = np.ones(5) / 5
        smooth = np.stack([np.convolve(noise[:, j], kernel, mode='valid') for j in range(noise.shape[1])], 1)
        out[:, 7:] += smooth[:n] * np.sqrt(5)
    elif condition == 'jitter':
        out[:, 7:] += rng.normal(0, 0.03, (n, ref.shape[1] - 7))
        out[:, :3] += rng.normal(0, 0.01, (n, 3))
    elif condition.startswith('height'):
        out[:, 2] += float(condition[6:]) / 100.0
    elif condition == 'foot_sliding':
        out[:, 1] += 0.3 * np.arange(n) / fps
    else:
        raise ValueError(f'unknown condition {condition!r}; known: {", ".join(CONDITIONS)}')
    return out


def _lowest_and_joints(tracker: Tracker, qpos: np.ndarray):
    mj, m, d = tracker._mj, tracker.model, tracker.data
    saved = tracker._get_state()
    lowest, joints = np.empty(len(qpos)), np.empty((len(qpos), len(JOINTS), 3))
    for k, q in enumerate(qpos):
        d.qpos[:] = q
        mj.mj_kinematics(m, d)
        lowest[k] = tracker._lowest_point()
        joints[k] = tracker._sites(d)
    tracker._set_state(saved)
    return lowest, joints


def _motion_metrics(joints, lowest, contact, clean_joints, success=None) -> dict:
    feet_contact = np.repeat(contact, 2, axis=1)[:, [0, 2, 1, 3]] if contact.shape[1] == 2 else contact
    return {
        'success': metrics.success_rate(success) if success is not None else 1.0,
        'tracking_error_mm': metrics.mpjpe(joints, clean_joints),
        'foot_skating_mm': metrics.foot_skating(joints[:, FEET], feet_contact),
        'penetration_mm': metrics.ground_penetration(lowest),
        'max_penetration_mm': metrics.max_penetration(lowest),
        'floating_mm': metrics.floating(lowest, contact.any(axis=1)),
    }


def _sim_contacts(res) -> np.ndarray:
    """(N, 4) contact of left ankle, right ankle, left toes, right toes in the simulation."""
    names = ('left_ankle', 'right_ankle', 'left_foot', 'right_foot')
    return np.array([[next(c.in_contact for c in cs if c.body == b) for b in names] for cs in res.contacts])


def run(data_dir: str | Path, conditions=CONDITIONS, clips: list[str] | None = None,
        config: TrackerConfig = TrackerConfig(), progress: bool = True) -> dict:
    """Run the benchmark; returns the result dict (see :func:`format_table`)."""
    from tqdm import tqdm
    data_dir = Path(data_dir)
    index = json.loads((data_dir / 'index.json').read_text())
    test = [c for c in index['clips'] if c['split'] == 'test' and (not clips or any(s in c['clip'] for s in clips))]
    if not test:
        raise FileNotFoundError(f'{data_dir}: no test-split clips (run physguide data build first)')
    rng = np.random.default_rng(0)
    acc = {c: {'reference': [], 'simulated': [], 'frames': 0} for c in conditions}
    wall_track = steps = 0.0
    raw_time = 0.0
    for entry in tqdm(test, desc='bench tracker', unit='clip', disable=not progress):
        clip = load_clip(data_dir / 'clips' / f'{entry["clip"]}.npz')
        dims = body_from_json(data_dir / 'bodies' / f'{clip["body"]}.json')
        tracker = Tracker(build_humanoid(dims), config)
        clean = clip['qpos'].astype(np.float64)
        labels = np.asarray(clip['contacts'], bool)
        _, clean_joints = _lowest_and_joints(tracker, clean)
        for cond in conditions:
            ref = perturb(clean, cond, rng, config.fps)
            ref_low, ref_joints = _lowest_and_joints(tracker, ref)
            tracker._committed = None
            t0 = time.perf_counter()
            res = tracker.simulate(ref, commit=len(ref))
            dt = time.perf_counter() - t0
            if cond == 'clean':
                wall_track += dt
                steps += len(ref) * config.substeps
                raw_time += _raw_steps(tracker, clean[0], len(ref) * config.substeps)
            sim_low, _ = _lowest_and_joints(tracker, res.qpos)
            w = len(ref)
            acc[cond]['frames'] += w
            acc[cond]['reference'].append((w, _motion_metrics(ref_joints, ref_low, labels, clean_joints)))
            acc[cond]['simulated'].append((w, _motion_metrics(res.joints, sim_low, _sim_contacts(res),
                                                              clean_joints, res.success)))
    result = {'clips': [c['clip'] for c in test], 'config': config.__dict__, 'conditions': {}}
    for cond, a in acc.items():
        total = a['frames']
        row = {'frames': total}
        for side in ('reference', 'simulated'):
            keys = a[side][0][1].keys()
            # frame-weighted means over clips, except the maximum, which is the maximum
            row[side] = {k: round(max(m[k] for _, m in a[side]) if k.startswith('max_')
                                  else sum(w * m[k] for w, m in a[side]) / total, 4) for k in keys}
        result['conditions'][cond] = row
    sim_seconds = steps / (config.fps * config.substeps)
    result['speed'] = {'simulated_seconds_per_wall_second': round(sim_seconds / wall_track, 2),
                       'tracker_over_raw_mj_step': round(wall_track / max(raw_time, 1e-9), 2),
                       'mj_steps': int(steps), 'tracker_wall_s': round(wall_track, 3),
                       'raw_mj_step_wall_s': round(raw_time, 3)}
    return result


def _raw_steps(tracker: Tracker, q0: np.ndarray, n: int) -> float:
    """Wall time of ``n`` plain mj_step calls of the tracker's model from ``q0``."""
    mj, m = tracker._mj, tracker.model
    d = mj.MjData(m)
    d.qpos[:] = q0
    d.ctrl[:] = np.clip(q0[7:], tracker.ctrl_lo, tracker.ctrl_hi)
    t0 = time.perf_counter()
    for _ in range(n):
        mj.mj_step(m, d)
    return time.perf_counter() - t0


def format_table(result: dict) -> str:
    head = (f'{"condition":<13}{"frames":>7} | {"success":>8}{"track mm":>9}{"skate":>7}{"pen":>6}{"maxpen":>7}'
            f'{"float":>7} | ref: {"skate":>6}{"pen":>6}{"maxpen":>7}{"float":>7}')
    rows = [head, '-' * len(head)]
    for cond, r in result['conditions'].items():
        s, f = r['simulated'], r['reference']
        rows.append(f'{cond:<13}{r["frames"]:>7} | {s["success"]:>8.3f}{s["tracking_error_mm"]:>9.1f}'
                    f'{s["foot_skating_mm"]:>7.1f}{s["penetration_mm"]:>6.1f}{s["max_penetration_mm"]:>7.1f}'
                    f'{s["floating_mm"]:>7.1f} |      {f["foot_skating_mm"]:>6.1f}{f["penetration_mm"]:>6.1f}'
                    f'{f["max_penetration_mm"]:>7.1f}{f["floating_mm"]:>7.1f}')
    sp = result['speed']
    rows.append(f'speed: {sp["simulated_seconds_per_wall_second"]:.1f} simulated s per wall s; tracker / raw '
                f'mj_step = {sp["tracker_over_raw_mj_step"]:.2f} ({sp["mj_steps"]} steps)')
    return '\n'.join(rows)
