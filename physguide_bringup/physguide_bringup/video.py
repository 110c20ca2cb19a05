"""``physguide video``: one command from a video file to the recorded outputs and what a person
looks at.

It runs the real node graph, not a shortcut:

1. the video becomes an image bag (``physguide bag from-video``: ``/image`` and ``/camera_info``
   for every frame, stamped with the video's frame times);
2. ``physguide run -c config/video.yaml`` plays it, paced by the detector's answers so that no
   image is dropped, through keypoint_detector -> motion_estimator <-> physics_tracker, and
   records the outputs (MCAP): keypoints, the detector's 3D, every status, joint_states,
   root_pose, contacts, the camera pose in use and the body;
3. from the recording: ``motion.bvh`` (the simulated human), ``overlay.mp4`` (the detections and
   the simulated skeleton on the real frames), ``humanoid.mp4`` / ``humanoid.png`` (the simulated
   humanoid, feet in contact circled) and ``contacts_and_error.png`` (foot heights, contacts,
   tracking error), then a summary: frames in, frames out by status, speed, feet against the
   floor, and how far the simulated body projects from the detections.

The camera: ``--camera-info`` (a ROS camera_info YAML) or ``--fov`` (a pinhole, default 60
degrees across the width) for the intrinsics; ``--camera-pose`` (a YAML with ``height``,
``pitch_deg``, ``roll_deg``, ``yaw_deg``, or OpenCV extrinsics ``rotation`` and ``translation``)
for where it stands. Without ``--camera-pose`` the estimator finds the camera's height, pitch and
roll from the person's feet over the first seconds; the floor is then the surface the person
stands on. Without ``--camera-info`` or ``--fov`` the intrinsics are a guess, and so is the
distance the estimate puts the person at: each final pose is then moved across the floor onto
its detections (``motion_estimator.root_from_keypoints``; on the shared outdoor clip the
simulated body's keypoints came to sit a median 13.6 % of its image height from the detections
instead of 24.7 %); ``-p motion_estimator.root_from_keypoints=false`` turns it off.
"""

from __future__ import annotations

import shutil
import subprocess
import sys
import threading
import time
from collections import Counter
from pathlib import Path

import numpy as np
import yaml

from .bagio import BagError, decode_messages
from .paths import config_file


class VideoError(RuntimeError):
    """An input or option that cannot be used; the message says what to do."""


def _log(msg: str) -> None:
    print(f'[physguide video] {msg}', flush=True)


def _ns(stamp) -> int:
    return int(stamp.sec) * 1_000_000_000 + int(stamp.nanosec)


def camera_pose_parameters(path: str | Path) -> dict:
    """motion_estimator parameters from a camera pose YAML: ``height`` (m, required in that form),
    ``pitch_deg`` (down positive), ``roll_deg``, ``yaw_deg``; or ``rotation`` (Rodrigues 3, quaternion
    w x y z 4, or a 3x3 / 9-value matrix; world -> camera) and ``translation`` (3 values, m) of
    ``x_cam = R x_world + t`` with the world's z up and the floor at z = 0."""
    from physguide_perception.motion import MotionError, camera_pose_from_extrinsics
    try:
        doc = yaml.safe_load(Path(path).read_text())
    except (OSError, yaml.YAMLError) as err:
        raise VideoError(f'--camera-pose {path}: cannot read it ({err})') from None
    if not isinstance(doc, dict):
        raise VideoError(f'--camera-pose {path}: expected a mapping (height/pitch_deg/... or rotation/translation)')
    if 'rotation' in doc or 'translation' in doc:
        rot = np.asarray(doc.get('rotation', []), dtype=np.float64).ravel().tolist()
        trans = np.asarray(doc.get('translation', []), dtype=np.float64).ravel().tolist()
        try:
            camera_pose_from_extrinsics(rot, trans)
        except MotionError as err:
            raise VideoError(f'--camera-pose {path}: {err}') from None
        return {'camera_rotation': rot, 'camera_translation': trans, 'camera_from_feet': False}
    if 'height' not in doc:
        raise VideoError(f'--camera-pose {path}: give height (and pitch_deg, roll_deg, yaw_deg) or rotation and '
                         'translation')
    out = {'camera_from_feet': False}
    for key in ('height', 'pitch_deg', 'roll_deg', 'yaw_deg'):
        if key in doc:
            try:
                out[f'camera_{key}'] = float(doc[key])
            except (TypeError, ValueError):
                raise VideoError(f'--camera-pose {path}: {key} must be a number, got {doc[key]!r}') from None
    if not 0.05 <= out['camera_height'] <= 100:
        raise VideoError(f'--camera-pose {path}: height {out["camera_height"]} m is not a camera height')
    return out


class _Progress:
    """A progress bar over the detector's statuses (one per image), from a probe node."""

    def __init__(self, total: int):
        import rclpy
        from rclpy.executors import SingleThreadedExecutor
        from rclpy.qos import QoSProfile, ReliabilityPolicy
        from tqdm import tqdm

        from physguide_msgs.msg import TrackingStatus
        self.bar = tqdm(total=total, desc='graph', unit='image')
        self.context = rclpy.Context()
        rclpy.init(context=self.context)
        self.node = rclpy.create_node('physguide_video_progress', context=self.context)
        qos = QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE)
        self.node.create_subscription(TrackingStatus, '/keypoints/detector_status', lambda _m: self.bar.update(1), qos)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)
        self.thread = threading.Thread(target=self._spin, daemon=True)
        self.thread.start()

    def _spin(self) -> None:
        try:
            self.executor.spin()
        except Exception:  # noqa: BLE001 - the context shut down
            pass

    def close(self) -> None:
        self.executor.shutdown(timeout_sec=2.0)
        self.node.destroy_node()
        self.context.try_shutdown()
        self.thread.join(timeout=2.0)
        self.bar.close()


def read_video_run(outputs: Path) -> dict:
    """The recorded outputs of a video run, by stamp (the layout of :func:`demo.read_run`)."""
    def load(topic):
        return [msg for _, msg in decode_messages(outputs, [topic])]
    infos = load('/camera_info')
    if not infos:
        raise BagError(f'{outputs}: no /camera_info recorded')
    poses = load('/motion/camera_pose')
    if poses:
        pose = poses[-1].pose
    else:                                   # nobody was seen: the estimator never chose a camera
        from physguide_physics.rotations import matrix_to_quat
        from types import SimpleNamespace as NS
        from physguide_perception.motion import camera_pose_from_parameters
        rot, pos = camera_pose_from_parameters(1.5)
        q = matrix_to_quat(rot.T)
        pose = NS(position=NS(x=pos[0], y=pos[1], z=pos[2]), orientation=NS(w=q[0], x=q[1], y=q[2], z=q[3]))
    return {'inputs': load('/keypoints'), 'info': infos[0], 'camera_pose': pose, 'gt': {},
            'camera_poses_by_stamp': sorted((_ns(m.header.stamp), m.pose) for m in poses),
            'joints': {_ns(m.header.stamp): m for m in load('/joint_states')},
            'roots': {_ns(m.header.stamp): m.pose for m in load('/root_pose')},
            'contacts': {_ns(m.header.stamp): m for m in load('/contacts')},
            'status': {_ns(m.header.stamp): m for m in load('/tracking_status')},
            'estimator': {_ns(m.header.stamp): m for m in load('/motion/status')},
            'detector': {_ns(m.header.stamp): m for m in load('/keypoints/detector_status')},
            'camera_poses': len(poses)}


def video_frames(video: str | Path, fps: float | None, max_frames: int):
    """(stamp ns, BGR) of every frame, stamped as ``bag from-video`` stamps them (start 0)."""
    from .videobag import open_video, read_frames
    cap = open_video(video)
    try:
        for _k, t, bgr in read_frames(cap, fps, max_frames):
            yield int(round(t * 1e9)), bgr
    finally:
        cap.release()


def run_video(video: str | Path, out_dir: str | Path = 'build/video', *, height: float | None = None,
              body: str | Path | None = None, camera_info: str | Path | None = None, fov_deg: float | None = None,
              camera_pose: str | Path | None = None, fps: float | None = None, max_frames: int = 0,
              rate: float = 1.0, processes: bool = False, keep_bag: bool = False, params: list | None = None,
              progress: bool = True) -> int:
    from physguide_perception.training import subject_humanoid
    from physguide_physics.body import load_body
    from physguide_physics.humanoid import build_humanoid

    from .export import export_run
    from .videobag import DEFAULT_FOV_DEG, VideoBagError, load_camera_yaml, write_video_bag
    out = Path(out_dir)
    try:
        if body is not None and height is not None:
            raise VideoError('give --body or --height, not both')
        if body is not None and not Path(body).is_file():
            raise VideoError(f'--body {body}: no such file')
        if not Path(video).is_file():
            raise VideoError(f'{video}: no such video file')
        if not 0.01 <= rate <= 1000:
            raise VideoError(f'--rate {rate}: must lie in 0.01 .. 1000')
        pose_params = camera_pose_parameters(camera_pose) if camera_pose else {}
        camera = load_camera_yaml(camera_info) if camera_info else None
        humanoid = subject_humanoid(body) if body else build_humanoid(load_body('', float(height or 1.75), 0.0))
    except (VideoError, VideoBagError, ValueError) as err:
        _log(f'error: {err}')
        return 1
    out.mkdir(parents=True, exist_ok=True)
    bag, outputs = out / 'input_bag', out / 'outputs'
    shutil.rmtree(bag, ignore_errors=True)
    shutil.rmtree(outputs, ignore_errors=True)
    _log(f'1/3 {video} -> image bag {bag}')
    try:
        summary = write_video_bag(video, bag, fps=fps, camera=camera, fov_deg=fov_deg or DEFAULT_FOV_DEG,
                                  max_frames=max_frames, progress=progress)
    except VideoBagError as err:
        _log(f'error: {err}')
        return 1
    n_in = summary['frames']
    _log(f'    {n_in} frames, {summary["width"]}x{summary["height"]}, {summary["fps"]:.2f} fps, '
         f'fx {summary["fx"]:.1f} px')
    who = {'body': str(body)} if body else {'height': float(height or 1.75)}
    overrides = {'bag_player.bag': str(bag), 'bag_player.rate': float(rate), 'bag_recorder.output': str(outputs)}
    for node in ('motion_estimator', 'physics_tracker'):
        overrides.update({f'{node}.{k}': v for k, v in who.items()})
    overrides.update({f'motion_estimator.{k}': v for k, v in pose_params.items()})
    if camera is None and fov_deg is None:
        # guessed intrinsics: the estimate's distance cannot be trusted, its image can (see the docstring)
        overrides['motion_estimator.root_from_keypoints'] = True
    for key, value in params or []:
        overrides[key] = value
    cmd = [sys.executable, '-m', 'physguide_bringup.cli', 'run', '-c', str(config_file('video.yaml'))]
    for key, value in overrides.items():
        cmd += ['-p', f'{key}={yaml.safe_dump(value, default_flow_style=True).strip().removesuffix("...").strip()}']
    if processes:
        cmd.append('--processes')
    log_path = out / 'graph.log'
    _log(f'2/3 physguide run -c config/video.yaml ({"one process per node" if processes else "one process"}; '
         f'camera pose {"from " + str(camera_pose) if camera_pose else "estimated from the feet"}); log {log_path}')
    bar = _Progress(n_in) if progress else None
    t0 = time.monotonic()
    try:
        with open(log_path, 'w') as log:
            res = subprocess.run(cmd, stdout=log, stderr=subprocess.STDOUT)
    finally:
        if bar is not None:
            bar.close()
    wall = time.monotonic() - t0
    graph_log = log_path.read_text(errors='replace')
    if res.returncode != 0:
        _log(f'physguide run failed with exit code {res.returncode}; the end of {log_path}:')
        print('\n'.join(graph_log.splitlines()[-25:]), file=sys.stderr)
        return res.returncode
    _log('3/3 BVH, overlay, rendering and plots from the recording')
    try:
        run = read_video_run(outputs)
    except BagError as err:
        _log(f'error: {err}')
        return 1
    lines = []
    files = {'recorded outputs': outputs}
    if run['joints']:
        lines = export_run(outputs, humanoid, bvh=out / 'motion.bvh')
        files['bvh'] = out / 'motion.bvh'
    from .demo import write_outputs
    drawn = write_outputs(run, humanoid, out, fps=summary['fps'] if np.isfinite(summary['fps']) else 30.0,
                          frames=video_frames(video, fps, max_frames))
    files.update(drawn['files'])
    if not keep_bag:
        shutil.rmtree(bag, ignore_errors=True)
    else:
        files['input image bag'] = bag
    # the summary
    detector = Counter(m.reason for m in run['detector'].values())
    estimator = Counter(m.reason for m in run['estimator'].values())
    kp_stamps = {_ns(m.header.stamp) for m in run['inputs']}
    answered = set(run['detector'])
    missing_detector = n_in - len(answered)
    missing_estimator = len(kp_stamps - set(run['estimator']))
    fmt = lambda c: ', '.join(f'{k} {v}' for k, v in sorted(c.items())) or 'none'  # noqa: E731
    camera_line = next((ln.split('] ', 2)[-1] for ln in graph_log.splitlines() if 'camera from the feet' in ln
                        or 'camera not estimated' in ln), 'camera pose from ' + str(camera_pose) if camera_pose else '')
    start = next((float(ln.split('[')[2].split(']')[0]) for ln in graph_log.splitlines()
                  if '[bag_player]: playing' in ln), None)
    end = next((float(ln.split('[')[2].split(']')[0]) for ln in graph_log.splitlines()
                if '[bag_player]: finished' in ln), None)
    contact = drawn['contact_lowest_mm']
    reproj = drawn['reprojection']
    swaps = drawn['legs_swapped']
    _log('outputs:')
    for name, path in files.items():
        print(f'  {name:<24} {path}')
    for line in lines:
        print(f'  {line}')
    ok = estimator.get('ok', 0)
    playing = f'{n_in / (end - start):.1f} images/s while playing ({end - start:.1f} s), ' if start and end and end > start \
        else ''
    print(f'\nSummary: {n_in} frames in ({summary["duration_s"]:.1f} s of video at {summary["fps"]:.1f} fps, '
          f'{summary["width"]}x{summary["height"]}).\n'
          f'  detector: {fmt(detector)}' + (f'; {missing_detector} images without a status' if missing_detector else '')
          + f'\n  estimator: {fmt(estimator)}'
          + (f'; {missing_estimator} keypoint frames without a status' if missing_estimator else '')
          + f'\n  tracked ok: {ok} of {n_in} frames ({100 * ok / max(n_in, 1):.1f} %), {drawn["frames_out"]} '
          f'joint_states out'
          + (f'\n  {camera_line}' if camera_line else '')
          + (f'\n  feet against the floor in tracked frames with a foot in contact: lowest point of the body median '
             f'{np.median(contact):.1f} mm, 95 % within {np.percentile(np.abs(contact), 95):.1f} mm '
             f'({len(contact)} frames)' if len(contact) else '')
          + (f'\n  simulated keypoints against the detections in tracked frames: median '
             f'{100 * np.median(reproj[:, 0]):.1f} % of the body\'s height in the image (90 % within '
             f'{100 * np.percentile(reproj[:, 0], 90):.1f} %), the body drawn {np.median(reproj[:, 1]):.2f} times '
             f'the detected height ({len(reproj)} frames)' if len(reproj) else '')
          + (f'\n  legs swapped against the detections (knees and ankles closer to the other side\'s): '
             f'{int(swaps.sum())} of {len(swaps)} tracked frames'
             + (f' (frames {", ".join(str(k) for k in drawn["legs_swapped_frames"][:10])}'
                f'{" ..." if swaps.sum() > 10 else ""})' if swaps.any() else '') if len(swaps) else '')
          + f'\n  speed: {playing}{n_in / wall:.1f} frames/s over the whole graph run ({wall:.1f} s, start-up '
          f'included); every frame accounted for: '
          f'{"yes" if missing_detector == 0 and missing_estimator == 0 else "NO"}')
    return 0 if missing_detector == 0 and missing_estimator == 0 else 1
