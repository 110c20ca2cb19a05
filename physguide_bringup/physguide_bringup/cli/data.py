"""``physguide data build | synth | show``: the data set from motion capture, synthetic bags, pictures."""

from __future__ import annotations

from pathlib import Path

from .common import add_group, default_mocap, error, log_skip, write_json


def cmd_data_build(args) -> int:
    from physguide_physics.dataset import build, format_report
    from physguide_physics.mocap.clip import MocapError
    mocap = args.mocap or default_mocap()
    if not mocap:
        return error('physguide data build', 'give --mocap <dir of BVH / ASF-AMC / FBX files> (no '
                    '../shared/data/mocap or $PHYSGUIDE_DATA/mocap here)', 2)
    try:
        report = build(mocap, args.out, progress=not args.no_progress, only=args.only, unit=args.unit, up=args.up,
                       workers=args.workers, log=log_skip,
                       **({} if args.max_error_mm is None else {'max_error_mm': args.max_error_mm}))
    except MocapError as err:
        return error('physguide data build', str(err))
    print(format_report(report, clips=not args.summary))
    if args.json:
        write_json(args.json, report, 'report')
    if not report['clips']:
        return error('physguide data build', f'nothing built: all {len(report["failed"])} files failed (reasons above)')
    print(f'data set: {args.out} (index.json, clips/, bodies/)')
    return 0


def cmd_data_synth(args) -> int:
    args.clip = args.clip or args.clip_option
    if not args.clip:
        return error('physguide data synth', 'give the clip: physguide data synth <clip> -o <bag>', 2)
    from ..bagio import BagError
    from ..datatools import DataToolError, resolve_clip, write_synth_bag
    try:
        summary = write_synth_bag(resolve_clip(args.clip, args.data), args.data, args.out, seed=args.seed,
                                  storage=args.storage)
    except (DataToolError, BagError) as err:
        return error('physguide data synth', str(err))
    print(f'wrote {args.out}: {summary["frames"]} frames ({summary["dropped"]} dropped detections), '
          f'camera at {summary["camera"]["position"]} m, fx {summary["camera"]["fx"]} px, seed {summary["seed"]}')
    return 0


def cmd_data_show(args) -> int:
    from physguide_physics.robot.mapping import RobotRetargetError

    from ..datatools import DataToolError, resolve_clip, show_clip, show_robot
    try:
        path = resolve_clip(args.clip, args.data)
        if args.robot:
            out = args.out or str(Path(args.data) / 'show' / f'{path.stem}_{Path(args.robot).stem}')
            files = show_robot(path, args.data, out, robot=args.robot, frames=args.frames, video=not args.no_video,
                               model=args.robot_model)
        else:
            out = args.out or str(Path(args.data) / 'show' / path.stem)
            files = show_clip(path, out, frames=args.frames, video=not args.no_video)
    except (DataToolError, RobotRetargetError) as err:
        return error('physguide data show', str(err))
    for f in files:
        print(f)
    return 0


def add_arguments(sub) -> None:
    """Register the data command(s) on the ``physguide`` subparsers."""
    dsub = add_group(sub, 'data', 'motion capture data: build the data set, synthetic bags, pictures',
                  'Build the retargeted data set from BVH / ASF-AMC files, write synthetic observation bags, '
                  'and draw clips.', '<data command>')
    db = dsub.add_parser('build', help='retarget a directory of BVH / ASF-AMC / FBX files onto the humanoid',
                         description='Read every BVH, AMC (with its ASF) and FBX file under --mocap, also xz- or '
                                     'gzip-compressed (the format comes from the content), map it onto the '
                                     'canonical skeleton, resample to 30 fps, fit a body per subject, retarget, and '
                                     'write clips/, bodies/ and index.json under --out. Unchanged inputs are '
                                     'cached. A file that cannot be used is skipped with one line saying why; exit '
                                     '1 only when nothing could be built.')
    db.add_argument('--mocap', help='directory of motion capture (default: ../shared/data/mocap when present)')
    db.add_argument('--workers', type=int, help='processes reading and retargeting (default: one per CPU, '
                    'at most 8)')
    db.add_argument('--summary', action='store_true', help='print the failures and the summary, not the table '
                    'of every clip')
    db.add_argument('--out', '-o', default='build/data', help='output directory (default build/data)')
    db.add_argument('--json', help='also write the report (per clip: frames, duration, errors) here')
    db.add_argument('--only', nargs='+', help='only clips whose id contains one of these strings')
    db.add_argument('--unit', type=float, help='metres per file unit for every file (default: from the file '
                    'where it says, else inferred from the body height)')
    db.add_argument('--up', choices=('+x', '-x', '+y', '-y', '+z', '-z'),
                    help='up axis of every file (default: inferred, the head is up)')
    db.add_argument('--max-error-mm', type=float, metavar='MM',
                    help='skip clips whose mean retargeting error per joint is larger than this '
                    '(default 20 mm, dataset.MAX_ERROR_MM; 0 keeps every clip)')
    db.add_argument('--no-progress', action='store_true', help='no progress bars')
    db.set_defaults(func=cmd_data_build)
    ds = dsub.add_parser('synth', help='synthetic keypoint bag of a built clip',
                         description='Project the clip\'s humanoid through a random camera (seeded), apply the '
                                     'detector-error model and write keypoints, camera_info and ground truth '
                                     '(ground_truth/motion, ground_truth/joint_states, ground_truth/camera_pose).')
    ds.add_argument('clip', nargs='?', help='clip id (or a unique part of it, or its .npz)')
    ds.add_argument('--clip', dest='clip_option', metavar='CLIP', help='the same as the positional clip (older form)')
    ds.add_argument('--data', default='build/data', help='built data set (default build/data)')
    ds.add_argument('--out', '-o', required=True, help='bag directory to create')
    ds.add_argument('--seed', type=int, default=0, help='seed of camera and detector errors (default 0)')
    ds.add_argument('--storage', choices=('mcap', 'sqlite3'), default='mcap', help='bag storage format')
    ds.set_defaults(func=cmd_data_synth)
    dw = dsub.add_parser('show', help='draw a clip: mocap and humanoid side by side, foot contacts',
                         description='Write <out>.png (image strip: mocap skeleton and retargeted humanoid), '
                                     '<out>.mp4 (the whole clip) and <out>_feet.png (foot heights, contacts).')
    dw.add_argument('clip', help='clip id (or a unique part of it, or its .npz)')
    dw.add_argument('--data', default='build/data', help='built data set (default build/data)')
    dw.add_argument('--out', '-o', help='output path without extension (default <data>/show/<clip>)')
    dw.add_argument('--frames', type=int, default=6, help='frames in the image strip (default 6)')
    dw.add_argument('--no-video', action='store_true', help='skip the mp4')
    dw.add_argument('--robot', help='draw the humanoid beside this robot (g1, h1 or a mapping YAML), retargeted; '
                    'the feet plot then shows the robot\'s soles')
    dw.add_argument('--robot-model', help='robot MJCF for --robot (default: the mapping\'s, in the data folder)')
    dw.set_defaults(func=cmd_data_show)
