"""``physguide video``: a video file through the whole graph, to outputs, BVH, videos and plots."""

from __future__ import annotations

from .common import parse_override


def cmd_video(args) -> int:
    from ..video import run_video
    return run_video(args.video, args.out, height=args.height, body=args.body, camera_info=args.camera_info,
                     fov_deg=args.fov, camera_pose=args.camera_pose, fps=args.fps, max_frames=args.max_frames,
                     rate=args.rate, processes=args.processes, keep_bag=args.keep_bag,
                     params=([('keypoint_detector.region', list(args.region))] if args.region else []) + args.param,
                     progress=not args.no_progress)


def add_arguments(sub) -> None:
    """Register the video command on the ``physguide`` subparsers."""
    v = sub.add_parser(
        'video', help='a video file through the whole graph: recorded outputs, BVH, overlay video, plots',
        description='Turn a video file into an image bag (as `physguide bag from-video` does), play it through '
                    'the node graph of config/video.yaml (keypoint_detector, motion_estimator, physics_tracker, '
                    'bag_recorder) with `physguide run`, paced so that no image is dropped, and write from the '
                    'recording: outputs/ (MCAP: keypoints, statuses, joint_states, root_pose, contacts, the camera '
                    'pose used), motion.bvh (the simulated human), overlay.mp4 (detections and the simulated '
                    'skeleton on the real frames), humanoid.mp4 and humanoid.png, contacts_and_error.png; print a '
                    'summary (frames in, frames out by status, speed, feet against the floor). Without '
                    '--camera-pose the camera height, pitch and roll are estimated from the person\'s feet. '
                    'Exit 0 when every frame is accounted for, 1 otherwise or for a bad input.')
    v.add_argument('video', help='video file (anything OpenCV\'s FFmpeg reads: mp4, avi, mkv, mov, ...)')
    v.add_argument('--out', '-o', default='build/video', help='output directory')
    who = v.add_mutually_exclusive_group()
    who.add_argument('--height', type=float, default=None,
                     help='standing height (m) of the person, for a standard body (default 1.75)')
    who.add_argument('--body', help='body JSON of the person (bodies/<id>.json of physguide data build)')
    cam = v.add_mutually_exclusive_group()
    cam.add_argument('--camera-info', metavar='YAML', help='ROS camera_info YAML of the video\'s camera (intrinsics, '
                                                          'distortion)')
    cam.add_argument('--fov', type=float, default=None, metavar='DEG',
                     help='without --camera-info: horizontal field of view of a pinhole camera (default 60)')
    v.add_argument('--camera-pose', metavar='YAML',
                   help='where the camera stands: height (m), pitch_deg (down positive), roll_deg, yaw_deg; or '
                        'rotation (Rodrigues, quaternion w x y z or 3x3, world -> camera) and translation (m) of '
                        'x_cam = R x_world + t, world z up, floor at z = 0. Default: estimated from the feet')
    v.add_argument('--region', type=float, nargs=4, metavar=('X0', 'Y0', 'X1', 'Y1'),
                   help='follow the person inside this part of the image (fractions of the width and height); '
                        'default: the whole image')
    v.add_argument('--fps', type=float, default=None, help='frame rate to stamp with, for files whose rate is wrong')
    v.add_argument('--max-frames', type=int, default=0, help='stop after this many frames (0: all)')
    v.add_argument('--rate', type=float, default=1.0,
                   help='playback speed factor; playback never outruns the detector (it is paced)')
    v.add_argument('--processes', action='store_true', help='one process per node')
    v.add_argument('--keep-bag', action='store_true', help='keep the image bag (input_bag/) after the run')
    v.add_argument('--param', '-p', action='append', default=[], type=parse_override, metavar='NODE.PARAM=VALUE',
                   help='override a node parameter of the graph (YAML value), repeatable')
    v.add_argument('--no-progress', action='store_true', help='no progress bars')
    v.set_defaults(func=cmd_video)
