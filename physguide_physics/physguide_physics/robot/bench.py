"""``physguide bench retarget``: the robot retargeter on the test split's ground-truth motion (ROS-free).

For every robot (default: the shipped G1 and H1) and every test-split clip of a built data set,
the clip's humanoid motion (qpos, with its contact labels) is retargeted frame by frame, as the
``robot_retargeter`` node does, and measured:

* ``effector_error_mm``: distance of the robot's sole and palm points to their scaled human
  targets (:mod:`.retarget`), mean and p95 over frames, for feet and hands;
* ``foot_sliding``: while the human foot is in contact (this frame and the one before), the
  robot sole's horizontal motion: mean and max per frame (mm) and the largest drift from where
  the stance began (``stance_drift_max_mm``; what "no sliding" is judged by); also after the
  safety stage (:mod:`.safety`: the human pose low-passed before the solver, velocity and limit
  clamps after it, as the streaming node sends it) as ``filtered_*``;
* ``limit_violations``: (frame, joint) pairs outside the joint ranges (tolerance 1e-6 rad);
  ``velocity_violations``: joint speeds above the velocity limits between frames; NaN frames;
* ``solve_ms`` p50 / p95 / max per frame (wall time, the first frame of each clip, which starts
  from the rest pose with more iterations, left out and given as ``first_frame_ms``) and
  ``fps`` (frames over the total solve time, first frames included).

Run with one BLAS thread (``make bench`` does) for one-core figures.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from .mapping import SHIPPED
from ..body import body_from_json
from .retarget import RetargetConfig, RobotRetargeter
from .safety import HumanLowPass, SafetyConfig, SafetyFilter


def stance_sliding(soles: np.ndarray, contact: np.ndarray) -> dict:
    """Sliding of (F, 2, 3) sole points while ``contact`` (F, 2) holds: per-frame steps and drift (m)."""
    steps, drift = [], []
    for s in range(soles.shape[1]):
        start = None
        for f in range(len(soles)):
            if not contact[f, s]:
                start = None
                continue
            if start is None:
                start = f
                continue
            steps.append(np.linalg.norm(soles[f, s, :2] - soles[f - 1, s, :2]))
            drift.append(np.linalg.norm(soles[f, s, :2] - soles[start, s, :2]))
    steps, drift = np.array(steps or [0.0]), np.array(drift or [0.0])
    return {'mean': float(steps.mean()), 'max': float(steps.max()), 'drift_max': float(drift.max()),
            'drift_p95': float(np.percentile(drift, 95))}


def _filtered_soles(rt: RobotRetargeter, qpos: np.ndarray, contact: np.ndarray, fps: float) -> np.ndarray:
    """Sole points of what the streaming retargeter sends: the human pose low-passed, retargeted,
    then velocity and limit clamps (see :mod:`.safety`)."""
    import mujoco
    lp = HumanLowPass(SafetyConfig().cutoff_hz)
    smooth = np.array([lp(q, 1.0 / fps) for q in qpos])
    rt.reset()
    res = rt.retarget_clip(smooth, contact)
    filt = SafetyFilter(rt.lower, rt.upper, rt.velocity_limit, SafetyConfig(cutoff_hz=0.0))
    data = mujoco.MjData(rt.model)
    out = np.empty((len(res.qpos), 2, 3))
    sites = [rt.sites['left_foot'], rt.sites['right_foot']]
    for f, q in enumerate(res.qpos):
        data.qpos[:] = q
        data.qpos[rt.qadr] = filt(q[rt.qadr], 1.0 / fps)
        mujoco.mj_kinematics(rt.model, data)
        out[f] = data.site_xpos[sites]
    return out


def run(data_dir: str | Path, robots=SHIPPED, clips: list[str] | None = None,
        config: RetargetConfig = RetargetConfig(), progress: bool = True) -> dict:
    """Run the benchmark; returns the result dict (keys in the module docstring)."""
    from tqdm import tqdm

    from ..dataset import load_clip
    from ..humanoid import build_humanoid
    data_dir = Path(data_dir)
    index_path = data_dir / 'index.json'
    if not index_path.is_file():
        raise FileNotFoundError(f'{data_dir}: no index.json (run physguide data build first)')
    index = json.loads(index_path.read_text())
    test = [c for c in index['clips'] if c['split'] == 'test' and (not clips or any(s in c['clip'] for s in clips))]
    if not test:
        raise FileNotFoundError(f'{data_dir}: no test-split clips (run physguide data build first)')
    result = {'clips': [c['clip'] for c in test], 'config': dict(config.__dict__), 'robots': {}}
    for robot in robots:
        solvers = {}
        acc = {k: [] for k in ('err', 'solve', 'first', 'steps', 'drift', 'fsteps', 'fdrift')}
        frames = viol = vel_viol = nan_frames = fallbacks = 0
        info = {}
        for entry in tqdm(test, desc=f'bench retarget {robot}', unit='clip', disable=not progress):
            clip = load_clip(data_dir / 'clips' / f'{entry["clip"]}.npz')
            body = str(clip['body'])
            if body not in solvers:
                hum = build_humanoid(body_from_json(data_dir / 'bodies' / f'{body}.json'))
                solvers[body] = RobotRetargeter(robot, hum, config=config)
            rt = solvers[body]
            info = {'model': rt.model_path, 'joints': len(rt.joint_names)}
            contact = np.asarray(clip['contacts'], bool)
            res = rt.retarget_clip(clip['qpos'].astype(np.float64), contact)
            n = len(res.qpos)
            frames += n
            fallbacks += res.fallbacks
            acc['err'].append(res.effector_error)
            acc['first'].append(res.solve_s[0])
            acc['solve'].append(res.solve_s[1:])
            nan = ~np.all(np.isfinite(res.qpos), axis=1)
            nan_frames += int(nan.sum())
            viol += int(np.sum((res.joints < rt.lower - 1e-6) | (res.joints > rt.upper + 1e-6)))
            speed = np.abs(np.diff(res.joints, axis=0)) * config.fps
            vel_viol += int(np.sum(speed > rt.velocity_limit * (1 + 1e-6) + 1e-9))
            for key, soles in (('', res.soles), ('f', _filtered_soles(rt, clip['qpos'].astype(np.float64), contact, config.fps))):
                sl = stance_sliding(soles, contact)
                acc[key + 'steps'].append((sl['mean'], sl['max'], int(np.sum(contact[1:] & contact[:-1]))))
                acc[key + 'drift'].append((sl['drift_max'], sl['drift_p95']))
            result.setdefault('scales', {})[f'{robot}/{body}'] = {'leg': round(rt.leg_scale, 4),
                                                                 'arm': round(rt.arm_scale, 4)}
        err = np.concatenate(acc['err']) * 1000
        solve = np.concatenate(acc['solve']) * 1000
        total_s = float(solve.sum() / 1000 + sum(acc['first']))

        def sliding(prefix):
            steps, drift = acc[prefix + 'steps'], acc[prefix + 'drift']
            w = np.array([s[2] for s in steps], float)
            return {f'{prefix}mean_mm_per_frame': round(float(np.sum([s[0] for s in steps] * w) / max(w.sum(), 1))
                                                        * 1000, 3),
                    f'{prefix}max_mm_per_frame': round(max(s[1] for s in steps) * 1000, 2),
                    f'{prefix}stance_drift_max_mm': round(max(d[0] for d in drift) * 1000, 2),
                    f'{prefix}stance_drift_p95_mm_worst_clip': round(max(d[1] for d in drift) * 1000, 2)}
        result['robots'][robot] = {
            **info, 'frames': frames,
            'effector_error_mm': {'feet_mean': round(float(err[:, :2].mean()), 1),
                                  'feet_p95': round(float(np.percentile(err[:, :2], 95)), 1),
                                  'hands_mean': round(float(err[:, 2:].mean()), 1),
                                  'hands_p95': round(float(np.percentile(err[:, 2:], 95)), 1)},
            'foot_sliding': {**sliding(''), **{k.replace('f', 'filtered_', 1): v for k, v in sliding('f').items()}},
            'limit_violations': viol, 'velocity_violations': vel_viol, 'nan_frames': nan_frames,
            'pin_fallback_frames': fallbacks,
            'solve_ms': {'p50': round(float(np.percentile(solve, 50)), 3),
                         'p95': round(float(np.percentile(solve, 95)), 3),
                         'max': round(float(solve.max()), 3),
                         'first_frame_ms_mean': round(float(np.mean(acc['first']) * 1000), 2)},
            'fps': round(frames / max(total_s, 1e-9), 1)}
    return result


def format_table(result: dict) -> str:
    head = (f'{"robot":<6}{"frames":>7} | {"feet mm":>8}{"p95":>6}{"hands mm":>9}{"p95":>6} | {"slide/fr":>9}'
            f'{"drift max":>10}{"filt drift":>11} | {"limit":>6}{"vel":>5}{"nan":>5} | {"p50 ms":>7}{"p95 ms":>7}'
            f'{"fps":>7}')
    rows = [head, '-' * len(head)]
    for robot, r in result['robots'].items():
        e, s, t = r['effector_error_mm'], r['foot_sliding'], r['solve_ms']
        rows.append(f'{robot:<6}{r["frames"]:>7} | {e["feet_mean"]:>8.1f}{e["feet_p95"]:>6.1f}{e["hands_mean"]:>9.1f}'
                    f'{e["hands_p95"]:>6.1f} | {s["mean_mm_per_frame"]:>9.2f}{s["stance_drift_max_mm"]:>10.2f}'
                    f'{s["filtered_stance_drift_max_mm"]:>11.2f} | {r["limit_violations"]:>6}'
                    f'{r["velocity_violations"]:>5}{r["nan_frames"]:>5} | {t["p50"]:>7.2f}{t["p95"]:>7.2f}'
                    f'{r["fps"]:>7.0f}')
    rows.append('feet / hands: effector error to the scaled human targets; slide/fr: mean horizontal sole motion '
                'per stance frame (mm); drift max: largest sole drift within a stance (mm), raw and after the '
                'safety stage; limit / vel: violations; solve time per frame on one thread.')
    return '\n'.join(rows)
