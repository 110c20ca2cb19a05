"""``physguide demo``: the main job on the embedded sample input.

The sample input ships with the package (``sample_data/``): a synthetic keypoint bag of a
test-split clip (CMU subject 7, a walk, 129 frames at 30 fps: keypoints with the
detector-error model, camera_info, the camera's pose and ground truth) and the subject's body
file, both made by our own tools (``physguide data synth``), so the demo needs no data set.

It plays the bag through the whole graph (config/demo.yaml: bag_player -> motion_estimator <->
physics_tracker -> bag_recorder) with ``physguide run``, records the outputs to an MCAP bag,
and writes:

* ``overlay.mp4``: the input keypoints and the simulated skeleton reprojected into the camera,
  over a blank canvas (the input has no images);
* ``humanoid.mp4`` and ``humanoid.png``: the simulated humanoid (its geoms, painted), feet in
  contact circled;
* ``contacts_and_error.png``: foot heights and contacts of the simulation against the ground
  truth, and the joint error over time;

and prints where each file is and a summary (frames in, frames out, success rate, speed).
"""

from __future__ import annotations

import shutil
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

from .bagio import BagError, bag_info, decode_messages
from .paths import config_file

SAMPLE = Path(__file__).resolve().parent / 'sample_data' / 'walk_cmu_007_05'
SAMPLE_BODY = Path(__file__).resolve().parent / 'sample_data' / 'walk_cmu_007_05_body.json'


def _log(msg: str) -> None:
    print(f'[physguide demo] {msg}', flush=True)


def _ns(stamp) -> int:
    return int(stamp.sec) * 1_000_000_000 + int(stamp.nanosec)


def read_run(sample: Path, outputs: Path) -> dict:
    """Inputs, ground truth and recorded outputs, by stamp."""
    def load(bag, topic):
        return [msg for _, msg in decode_messages(bag, [topic])]
    inputs = load(sample, '/keypoints')
    info = load(sample, '/camera_info')[0]
    pose = load(sample, '/ground_truth/camera_pose')[0].pose
    gt = {_ns(m.header.stamp): np.array([[p.x, p.y, p.z] for p in m.positions]) for m in
          load(sample, '/ground_truth/motion')}
    joints = {_ns(m.header.stamp): m for m in load(outputs, '/joint_states')}
    roots = {_ns(m.header.stamp): m.pose for m in load(outputs, '/root_pose')}
    contacts = {_ns(m.header.stamp): m for m in load(outputs, '/contacts')}
    status = {_ns(m.header.stamp): m for m in load(outputs, '/tracking_status')}
    estimator = {_ns(m.header.stamp): m for m in load(outputs, '/motion/status')}
    return {'inputs': inputs, 'info': info, 'camera_pose': pose, 'gt': gt, 'joints': joints, 'roots': roots,
            'contacts': contacts, 'status': status, 'estimator': estimator}


def _camera(info, pose):
    from physguide_perception.motion import camera_from_info
    from physguide_physics.rotations import quat_to_matrix
    q = pose.orientation
    rot = quat_to_matrix(np.array([q.w, q.x, q.y, q.z])).T
    return camera_from_info({'k': list(info.k), 'width': info.width, 'height': info.height}, rot,
                            np.array([pose.position.x, pose.position.y, pose.position.z]))


def simulated_qpos(run: dict, humanoid) -> dict:
    """stamp -> (nq,) simulated qpos from joint_states and root_pose."""
    index = {n: i for i, n in enumerate(humanoid.hinges)}
    out = {}
    for st, js in run['joints'].items():
        root = run['roots'].get(st)
        if root is None:
            continue
        q = np.zeros(7 + len(humanoid.hinges))
        q[:7] = [root.position.x, root.position.y, root.position.z, root.orientation.w, root.orientation.x,
                 root.orientation.y, root.orientation.z]
        for n, v in zip(js.name, js.position):
            if n in index:
                q[7 + index[n]] = v
        out[st] = q
    return out


def contact_bodies(contacts) -> list[str]:
    """Bodies of a ContactArray that touch the floor and are a joint of the skeleton (the tracker
    reports the foot's bodies: left_ankle / right_ankle for the heel, left_foot / right_foot for
    the toes), in the message's order, without repeats."""
    from physguide_physics.skeleton import JOINTS
    if contacts is None:
        return []
    out = []
    for c in contacts.contacts:
        if c.in_contact and c.body_name in JOINTS and c.body_name not in out:
            out.append(c.body_name)
    return out


def write_outputs(run: dict, humanoid, out: Path, fps: float = 30.0, frames=None) -> dict:
    """The overlay video, the humanoid rendering and the contact plot of a run (see the module
    docstring). ``frames``: (stamp ns, BGR image) pairs of the input video in order, drawn under
    the overlay; None: a blank canvas at the input keypoints' stamps. ``run['gt']`` may be empty
    (real video): the plot then shows the tracker's error instead of the error against the truth."""
    import cv2
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt
    from physguide_perception.motion import Kinematics
    from physguide_physics.humanoid import PARENTS_OF_SITES
    from physguide_physics.skeleton import JOINTS

    from .datatools import _robot_silhouettes, _view
    cam = _camera(run['info'], run['camera_pose'])
    # the camera pose in effect at each frame (a run whose estimator changed it: the floor moved)
    changes = [(st, _camera(run['info'], pose)) for st, pose in run.get('camera_poses_by_stamp', [])]
    keypoints = {_ns(m.header.stamp): m for m in run['inputs']}
    if frames is None:
        w, h = int(run['info'].width), int(run['info'].height)
        frames = ((st, np.full((h, w, 3), 250, np.uint8)) for st in keypoints)
    sim = simulated_qpos(run, humanoid)
    kin = Kinematics(humanoid)
    edges = [(5, 7), (7, 9), (6, 8), (8, 10), (5, 6), (5, 11), (6, 12), (11, 12), (11, 13), (13, 15), (12, 14),
             (14, 16), (0, 5), (0, 6)]
    files = {}
    has_gt = bool(run['gt'])
    # 1. overlay: input keypoints (blue) and the reprojected simulated skeleton (green)
    path = out / 'overlay.mp4'
    writer = None
    sim_joints, lowest, reprojection, swapped = {}, {}, {}, {}
    stamps = []
    for st, img in frames:
        if writer is None:
            t0 = st
            writer = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*'mp4v'), fps, (img.shape[1], img.shape[0]))
            thick = max(2, int(round(img.shape[0] / 300)))
            font = max(0.45, img.shape[0] / 1000)
        stamps.append(st)
        m = keypoints.get(st)
        kp = np.column_stack([m.x, m.y, m.confidence]) if m is not None and len(m.x) == 17 else None
        if kp is not None:
            for a, b in edges:
                if kp[a, 2] > 0.05 and kp[b, 2] > 0.05:
                    cv2.line(img, (int(kp[a, 0]), int(kp[a, 1])), (int(kp[b, 0]), int(kp[b, 1])), (200, 120, 40),
                             thick, cv2.LINE_AA)
        if st in sim:
            j, coco, low = kin(sim[st][None], lowest=True)
            sim_joints[st], lowest[st] = j[0], low[0]
            now = next((c for s0, c in reversed(changes) if s0 <= st), changes[0][1] if changes else cam)
            status = run['estimator'].get(st)
            if kp is not None and status is not None and status.reason == 'ok':
                reprojection[st] = _reprojection(now, coco[0], kp)
                swapped[st] = _legs_swapped(now, coco[0], kp)
            uv, depth = now.project(j[0])
            for a, b in PARENTS_OF_SITES:
                if depth[a] > 0.1 and depth[b] > 0.1:
                    cv2.line(img, tuple(int(v) for v in uv[b]), tuple(int(v) for v in uv[a]), (40, 160, 40), thick,
                             cv2.LINE_AA)
        step = int(28 * font / 0.45)
        cv2.putText(img, f't = {(st - t0) * 1e-9:.2f} s   blue: input keypoints   green: simulated humanoid',
                    (10, step), cv2.FONT_HERSHEY_SIMPLEX, font, (60, 60, 60), max(1, thick // 2), cv2.LINE_AA)
        status = run['estimator'].get(st)
        text = f'estimator: {status.reason}' if status is not None else 'estimator: no status'
        det = run.get('detector', {}).get(st)
        if det is not None and det.reason != 'ok':
            text += f'   detector: {det.reason}'
        cv2.putText(img, text, (10, 2 * step), cv2.FONT_HERSHEY_SIMPLEX, font, (60, 60, 60), max(1, thick // 2),
                    cv2.LINE_AA)
        writer.write(img)
    if writer is not None:
        writer.release()
        files['overlay video'] = path
    # 2. the simulated humanoid, painted from its geoms
    import mujoco
    model = humanoid.model()
    data = mujoco.MjData(model)
    size = 360
    scale = size * 0.8 / max(humanoid.dims.height + 0.2, 1.0)
    feet = {'left_ankle': JOINTS.index('left_ankle'), 'right_ankle': JOINTS.index('right_ankle')}
    drawn = set()                       # stamps with a foot contact drawn

    def panel(st):
        img = np.full((size, size, 3), 255, np.uint8)
        cv2.line(img, (0, int(size * 0.9)), (size, int(size * 0.9)), (170, 170, 170), 1)
        data.qpos[:] = sim[st]
        mujoco.mj_kinematics(model, data)
        centre = sim[st][:3].copy()
        for _, hull, colour in _robot_silhouettes(model, data, centre, size, scale, 0):
            cv2.fillConvexPoly(img, hull, colour, cv2.LINE_AA)
            cv2.polylines(img, [hull], True, (70, 70, 90), 1, cv2.LINE_AA)
        for body in contact_bodies(run['contacts'].get(st)):
            q = _view(sim_joints[st][JOINTS.index(body)], centre, size, scale)
            cv2.circle(img, (int(q[0]), int(q[1])), 9, (0, 0, 230), 2, cv2.LINE_AA)
            drawn.add(st)
        cv2.putText(img, f'simulated humanoid  t = {(st - t0) * 1e-9:.2f} s', (8, 18), cv2.FONT_HERSHEY_SIMPLEX,
                    0.45, (60, 60, 60), 1, cv2.LINE_AA)
        return img
    done = [st for st in stamps if st in sim]
    if done:
        path = out / 'humanoid.mp4'
        writer = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*'mp4v'), fps, (size, size))
        for st in done:
            writer.write(panel(st))
        writer.release()
        files['humanoid video'] = path
        picks = [done[i] for i in np.linspace(0, len(done) - 1, 6).astype(int)]
        cv2.imwrite(str(out / 'humanoid.png'), np.concatenate([panel(st) for st in picks], axis=1))
        files['humanoid picture'] = out / 'humanoid.png'
    # 3. foot heights and contacts; joint error against the truth, or the tracker's error
    t = np.array([(st - t0) * 1e-9 for st in done])
    fig, axes = plt.subplots(3, 1, figsize=(10, 8), sharex=True)
    err = []
    for st in done:
        g = run['gt'].get(st)
        j = sim_joints[st]
        err.append(np.linalg.norm((j - j[:1]) - (g - g[:1]), axis=-1).mean() * 1000 if g is not None else np.nan)
    touching = {}
    for ax, (name, idx) in zip(axes[:2], feet.items()):
        if has_gt:
            ax.plot(t, [run['gt'][st][idx, 2] if st in run['gt'] else np.nan for st in done], 'k-', lw=1.2,
                    label='ground truth')
        ax.plot(t, [sim_joints[st][idx, 2] for st in done], color='tab:green', lw=1.2, label='simulated')
        side = name.split('_')[0]
        touch = [any(b.startswith(side + '_') for b in contact_bodies(run['contacts'].get(st))) for st in done]
        touching[side] = touch
        ax.fill_between(t, 0, 0.03, where=touch, color='tab:red', alpha=0.35, step='mid', label='simulated contact')
        ax.set_ylabel(f'{name.replace("_", " ")} z (m)')
        ax.legend(fontsize=8, loc='upper right')
    if has_gt:
        axes[2].plot(t, err, color='tab:purple')
        axes[2].set_ylabel('joint error (mm, pelvis-aligned)')
    else:
        axes[2].plot(t, [run['status'][st].tracking_error * 1000 if st in run['status'] else np.nan for st in done],
                     color='tab:purple')
        axes[2].set_ylabel('tracking error (mm, simulated\nagainst the estimate)')
    axes[2].set_xlabel('time (s)')
    ok = [run['status'][st].success for st in done if st in run['status']]
    axes[0].set_title(f'{len(done)} frames simulated, tracking success {100 * np.mean(ok) if ok else 0:.1f} %')
    fig.tight_layout()
    fig.savefig(out / 'contacts_and_error.png', dpi=100)
    plt.close(fig)
    files['contacts and error plot'] = out / 'contacts_and_error.png'
    # frames the tracker followed (a failed frame is re-seeded) with a foot in contact
    contact = [st for k, st in enumerate(done) if (touching['left'][k] or touching['right'][k])
               and st in run['status'] and run['status'][st].success]
    return {'files': files, 'frames_out': len(run['joints']), 'simulated': len(done),
            'contact_frames': len(drawn),
            'success': float(np.mean(ok)) if ok else 0.0,
            'mean_error_mm': float(np.nanmean(err)) if has_gt and err else float('nan'),
            'lowest_mm': float(np.min(list(lowest.values())) * 1000) if lowest else float('nan'),
            'contact_lowest_mm': np.array([lowest[st] * 1000 for st in contact]),
            'reprojection': np.array([v for v in reprojection.values() if np.isfinite(v[0])]).reshape(-1, 2),
            'legs_swapped': np.array([v for v in swapped.values() if v is not None], bool),
            'legs_swapped_frames': [k for k, st in enumerate(stamps) if swapped.get(st)],
            'frames_drawn': len(stamps)}


def _reprojection(camera, coco: np.ndarray, keypoints: np.ndarray, min_confidence: float = 0.5):
    """How far the simulated body's keypoint sites project from the detections of the same frame:
    (median distance, height of the projected body between its eyes and ankles), both as shares of the
    detected body's height in the image (eyes to ankles); NaN without confident eyes and ankles."""
    uv, depth = camera.project(coco)
    ok = (keypoints[:, 2] > min_confidence) & (depth > 0.1)
    if not ok[[1, 2, 15, 16]].all():
        return float('nan'), float('nan')
    height = float(keypoints[[15, 16], 1].mean() - keypoints[[1, 2], 1].mean())
    if height < 1.0:
        return float('nan'), float('nan')
    error = float(np.median(np.linalg.norm(uv[ok] - keypoints[ok, :2], axis=1))) / height
    return error, float(uv[[15, 16], 1].mean() - uv[[1, 2], 1].mean()) / height


#: COCO-17 left and right knees and ankles
LEGS = ((13, 14), (15, 16))


def _legs_swapped(camera, coco: np.ndarray, keypoints: np.ndarray, min_confidence: float = 0.5,
                  margin: float = 0.05):
    """Whether the simulated body's legs project onto the detections' other legs: the knees and
    ankles matched side for side lie further from the detections than matched crosswise, by more
    than ``margin`` of the detected body's height (eyes to ankles) per keypoint on average (legs
    that cross or overlap in the image are not counted). None without confident eyes, knees and
    ankles."""
    uv, depth = camera.project(coco)
    legs = [k for pair in LEGS for k in pair]
    if not ((keypoints[[1, 2] + legs, 2] > min_confidence).all() and (depth[legs] > 0.1).all()):
        return None
    height = float(keypoints[[15, 16], 1].mean() - keypoints[[1, 2], 1].mean())
    if height < 1.0:
        return None
    dist = lambda a, b: float(np.linalg.norm(uv[a] - keypoints[b, :2]))  # noqa: E731
    same = sum(dist(left, left) + dist(right, right) for left, right in LEGS)
    cross = sum(dist(left, right) + dist(right, left) for left, right in LEGS)
    return (same - cross) / (2 * len(LEGS)) > margin * height


def run_demo(out_dir: str | Path = 'build/demo', processes: bool = False, sample: str | Path | None = None,
             body: str | Path | None = None) -> int:
    from collections import Counter

    from physguide_perception.training import subject_humanoid
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    sample = Path(sample) if sample else SAMPLE
    body = Path(body) if body else SAMPLE_BODY
    try:                           # a damaged or unsuitable input: one line, before the graph starts
        topics = {t.name for t in bag_info(sample).topics}
        missing = sorted({'/keypoints', '/camera_info', '/ground_truth/camera_pose', '/ground_truth/motion'} - topics)
        if missing:
            raise BagError(f'{sample}: not a sample bag of physguide data synth (lacks {", ".join(missing)})')
    except BagError as err:
        _log(f'error: {err}')
        return 1
    outputs = out / 'outputs'
    shutil.rmtree(outputs, ignore_errors=True)
    cmd = [sys.executable, '-m', 'physguide_bringup.cli', 'run', '-c', str(config_file('demo.yaml')),
           '-p', f'bag_player.bag={sample}', '-p', f'bag_recorder.output={outputs}',
           '-p', f'motion_estimator.body={body}', '-p', f'physics_tracker.body={body}']
    if processes:
        cmd.append('--processes')
    _log(f'input: {sample} (keypoints, camera_info, camera pose, ground truth)')
    _log('running: physguide run -c config/demo.yaml ' + ' '.join(cmd[6:]))
    t0 = time.monotonic()
    res = subprocess.run(cmd)
    wall = time.monotonic() - t0
    if res.returncode != 0:
        _log(f'physguide run failed with exit code {res.returncode}')
        return res.returncode
    try:
        run = read_run(sample, outputs)
    except BagError as err:
        _log(f'error: {err}')
        return 1
    summary = write_outputs(run, subject_humanoid(body), out)
    n_in = len(run['inputs'])
    reasons = Counter(m.reason for m in run['estimator'].values())
    _log('outputs:')
    print(f'  recorded outputs  {outputs}  (physguide bag info {outputs})')
    for name, path in summary['files'].items():
        print(f'  {name:<17} {path}')
    accounted = len(run['estimator']) == n_in
    print(f'\nSummary: {n_in} keypoint frames in ({n_in / 30.0:.1f} s at 30 fps), {summary["frames_out"]} '
          f'joint_states out, tracking success {100 * summary["success"]:.1f} %, mean joint error '
          f'{summary["mean_error_mm"]:.0f} mm (pelvis-aligned, against the ground truth), lowest point of the '
          f'simulated body {summary["lowest_mm"]:.1f} mm, a foot contact drawn in {summary["contact_frames"]} of '
          f'{summary["simulated"]} frames. Estimator statuses: '
          f'{", ".join(f"{k} {v}" for k, v in sorted(reasons.items()))}; every input frame accounted for: '
          f'{"yes" if accounted else "NO"}. Graph wall time {wall:.1f} s including start-up '
          f'({n_in / max(wall, 1e-9):.1f} frames/s end to end at playback rate 1.0).')
    return 0 if accounted else 1
