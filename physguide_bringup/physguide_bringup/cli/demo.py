"""``physguide demo``: the main job on the embedded sample input."""

from __future__ import annotations


def cmd_demo(args) -> int:
    from ..demo import run_demo
    return run_demo(out_dir=args.out, processes=args.processes, sample=args.sample, body=args.body)


def add_arguments(sub) -> None:
    """Register the demo command(s) on the ``physguide`` subparsers."""
    d = sub.add_parser('demo', help='run the main job on the embedded sample input',
                       description='Play the shipped sample (a synthetic keypoint bag of a held-out walk, with '
                                   'camera_info, the camera pose and ground truth) through the whole graph '
                                   '(motion_estimator and physics_tracker) with physguide run, record the outputs '
                                   'and write an overlay video, a rendering of the simulated humanoid and plots of '
                                   'contacts and joint error; print a summary.')
    d.add_argument('--out', '-o', default='build/demo', help='output directory (default build/demo)')
    d.add_argument('--processes', action='store_true', help='one process per node')
    d.add_argument('--sample', help='another keypoint bag with /keypoints, /camera_info, /ground_truth/camera_pose '
                                    'and /ground_truth/motion (physguide data synth writes such bags)')
    d.add_argument('--body', help='body JSON for --sample (bodies/<id>.json of physguide data build)')
    d.set_defaults(func=cmd_demo)
