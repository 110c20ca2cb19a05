"""``physguide eval``: the ablation on held-out clips."""

from __future__ import annotations

import sys

from physguide_perception.fusion import ORIENTATIONS

from .common import check_stance_option, data_or_error, error, log_skip, write_json


def cmd_eval(args) -> int:
    from dataclasses import replace

    from physguide_perception.evaluate import ablation_rows, evaluate, format_activities, format_table
    from physguide_perception.sampling import EstimatorConfig
    try:
        base = replace(EstimatorConfig(), **{k: v for k, v in (('stride', args.stride), ('lookahead', args.lookahead),
                                                                ('min_frames', args.min_frames),
                                                                ('min_keypoints', args.min_keypoints),
                                                                ('smooth', args.smooth),
                                                                ('smooth_root', args.smooth_root),
                                                                ('window', args.window)) if v is not None})
        if args.root_fit:
            base = replace(base, root_fit=True)
        if args.no_ground:
            base = replace(base, ground=False)
        if args.ground_quantile is not None:
            base = replace(base, ground_quantile=args.ground_quantile)
        if args.level_feet is not None:
            base = replace(base, level_feet=args.level_feet)
        if args.ground_band is not None:
            base = replace(base, ground_band=args.ground_band)
        if args.no_fallback:
            base = replace(base, fallback=False)
        if args.mirror is not None:
            base = replace(base, sampler=replace(base.sampler, mirror=args.mirror))
        if args.landmark_weight is not None:
            base = replace(base, fusion=replace(base.fusion, weight=args.landmark_weight))
        if args.landmark_depth_weight is not None:
            base = replace(base, fusion=replace(base.fusion, depth_weight=args.landmark_depth_weight))
        if args.landmark_orientation:
            base = replace(base, fusion=replace(base.fusion, orientation=args.landmark_orientation))
        base.validate()
        from physguide_physics.tracker import STANCE_FOOT_RANGES, TrackerConfig
        tracker = TrackerConfig()
        for name in STANCE_FOOT_RANGES:
            value = getattr(args, name)
            if value is None:
                continue
            check_stance_option(name, value)
            tracker = replace(tracker, **{name: value})
    except ValueError as err:
        return error('physguide eval', str(err))
    from physguide_perception.runtime import DEFAULT_MODELS, trained_window
    trained = trained_window(args.models or DEFAULT_MODELS)
    if trained is not None and trained != base.window:
        print(f'physguide eval: note: --window {base.window} differs from the {trained} frames the networks were '
              'trained on (their model.json)', file=sys.stderr)
    data = args.data
    if args.mocap:
        from physguide_physics.dataset import build
        from physguide_physics.mocap.clip import MocapError
        data = args.work
        try:
            built = build(args.mocap, data, progress=not args.no_progress, log=log_skip)
        except (MocapError, OSError, ValueError) as err:
            return error('physguide eval', f'{args.mocap}: {err}')
        if not built['clips']:
            return error('physguide eval', f'{args.mocap}: no clip could be built: all {len(built["failed"])} '
                        'files failed (reasons above)')
        if built['failed']:
            print(f'physguide eval: {len(built["failed"])} of {len(built["failed"]) + len(built["clips"])} files '
                  'skipped (reasons above)', file=sys.stderr)
        split = 'all'
    else:
        split = args.split
        bad = data_or_error(data, 'physguide eval')
        if bad is not None:
            return bad
    rows = ablation_rows(args.best_s, base)
    if args.rows:
        # a key that is a whole row name picks that row only; any other key, every row containing it
        names = {r.name for r in rows}
        rows = [r for r in rows if any(k == r.name or (k not in names and k in r.name) for k in args.rows)]
    try:
        report = evaluate(data, split, rows, seed=args.seed, models_dir=args.models, workers=args.workers,
                          clips=args.clips, progress=not args.no_progress, plots=args.plots, cameras=args.cameras,
                          fps=args.fps, tracker=tracker)
    except ValueError as err:
        return error('physguide eval', str(err))
    print(format_table(report))
    if len(report['activities']) > 1:
        print()
        print(format_activities(report))
    if len(report['camera_kinds']) > 1:
        print()
        print(format_activities(report, 'camera_kinds', 'camera kind'))
    if args.plots:
        print(f'plots: {args.plots}/<clip>.png')
    if args.json:
        write_json(args.json, report, 'wrote')
    return 0


def add_arguments(sub) -> None:
    """Register the eval command(s) on the ``physguide`` subparsers."""
    ev = sub.add_parser('eval', help='the ablation on held-out clips: accuracy, plausibility, success, speed',
                        description='Run the streaming estimator on synthetic observations (seeded cameras, '
                                    'detector-error model) of the clips of --split, or of any folder of BVH / '
                                    'ASF-AMC files (--mocap), for each ablation row: encoder sample; encoder + '
                                    'tracking as post-processing; denoising without physics; physics-guided '
                                    'denoising with s = 1, 2, 3, 5 at T = 5; guidance without the gradient '
                                    'condition; T = 3, 7, 10 at --best-s.',
                        epilog='JSON keys: split, clips, seed, estimator{window, stride, lookahead}, tracker, '
                               'seconds, rows[]: row, frames, frames_with_pose, frames_without_pose (out of view; '
                               'left out of every metric), mpjpe (pelvis-aligned), '
                               'pa_mpjpe, root_error, e_s, sigma_s, accel_error, foot_skating, penetration, '
                               'floating, stance_ankle (mm; e_s and skating mm/frame, accel mm/frame^2), success '
                               '(0-1, NaN without physics), fps, physics, steps, guided, gradient; cameras; '
                               'activities{group: {clips, rows{row: metrics}}}; activity_of{clip: group}; '
                               'camera_kinds{kind: {clips, rows}}; camera_of{clip: {kind, width, height, fov_deg, '
                               'camera_height_m}}.')
    ev.add_argument('--split', default='test', choices=('train', 'val', 'test', 'unseen', 'all'), help='default test')
    ev.add_argument('--data', default='build/data', help='built data set (default build/data)')
    ev.add_argument('--mocap', help='a folder of BVH / ASF-AMC files to build (into --work) and score instead')
    ev.add_argument('--work', default='build/eval_data', help='where --mocap is built (default build/eval_data)')
    ev.add_argument('--models', help='ONNX model folder (default: the shipped models)')
    ev.add_argument('--json', help='also write the report to this JSON file')
    ev.add_argument('--plots', help='folder for per-clip plots (foot heights and contacts, joint error)')
    ev.add_argument('--rows', nargs='+', help='only these rows: a whole row name picks that row, any other text '
                    'every row whose name contains it')
    ev.add_argument('--clips', nargs='+', help='only clips whose id contains one of these')
    ev.add_argument('--best-s', type=int, default=1, help='s for the no-gradient and T rows (default 1)')
    ev.add_argument('--window', type=int, help='estimator window in every row, frames (default: the node\'s, 16; '
                    'the networks were trained on 16)')
    ev.add_argument('--stride', type=int, help='estimator stride in every row (default: the node\'s, 2)')
    ev.add_argument('--lookahead', type=int, help='estimator look-ahead in every row (default: the node\'s, 2)')
    ev.add_argument('--min-frames', type=int, help='frames before the first estimate of a track (default 8)')
    ev.add_argument('--min-keypoints', type=int, help='keypoints a detection needs to count (default 8)')
    ev.add_argument('--smooth', type=float, help='smoothing of joint angles, frames (default 2)')
    ev.add_argument('--smooth-root', type=float, help='smoothing of the root position, frames (default 8)')
    ev.add_argument('--landmark-weight', type=float,
                    help='share of the detector\'s 3D keypoints in the final pose of the rows that get them '
                         'across the image (0..1; 0: the encoder input only; default 0.7, the node\'s)')
    ev.add_argument('--landmark-depth-weight', type=float,
                    help='the share of the detector\'s 3D along the camera\'s optical axis (0..1; default '
                         '0.45, the node\'s)')
    ev.add_argument('--landmark-orientation', choices=ORIENTATIONS,
                    help='the body\'s orientation in the blend (the node\'s landmark_orientation): blend (the '
                         'detector\'s, solved with the articulation), ours (the detector\'s 3D rotated onto the '
                         'estimate first) or apart (the default: as ours, then the body turned by the weight of '
                         'the rotation between them)')
    ev.add_argument('--root-fit', action='store_true',
                    help='every row moves its final poses across the floor onto their detections '
                         '(the node\'s root_from_keypoints)')
    ev.add_argument('--no-ground', action='store_true',
                    help='every row tracks its kinematic poses where the estimate put them, not moved onto the '
                         'floor first (the node\'s ground_reference false)')
    ev.add_argument('--ground-quantile', type=float,
                    help='the floor level of a window: this quantile of its frames\' lowest points (0..1; '
                         'default 0.2; the node\'s ground_quantile)')
    ev.add_argument('--level-feet', type=float,
                    help='turn the standing feet of each final window this share of the way toward a level sole '
                         'before tracking (0..1; 0: off; the node\'s level_feet)')
    ev.add_argument('--ground-band', type=float,
                    help='then put each final frame whose lowest point is within this height (m) of the floor '
                         'onto it, frames above it moved as their neighbours (0: off; default 0.1; the node\'s ground_band)')
    ev.add_argument('--no-fallback', action='store_true',
                    help='the rows that denoise commit their denoised windows alone, without the encoder mean\'s '
                         'window as the tracker\'s fallback (by default, where a committed frame of the denoised '
                         'window fails and the mean\'s tracks every one, the tracker commits that instead; the '
                         'node\'s fallback false)')
    ev.add_argument('--stance-foot', type=float,
                    help='the tracker\'s ankle strategy in every row: share (0..2) of the world pitch and roll '
                         'between the simulated and the reference foot added to the ankle servos\' targets of each '
                         'foot on the floor (default 1; 0: off; the physics_tracker\'s stance_foot)')
    ev.add_argument('--stance-foot-tilt', type=float,
                    help='the ankle strategy leaves a foot alone while the reference\'s sole is tilted more than '
                         'this (rad) from level (default 0.45; the physics_tracker\'s stance_foot_tilt)')
    ev.add_argument('--stance-foot-height', type=float,
                    help='... or while the reference foot\'s lowest point is more than this (m) above the floor '
                         '(default 0.03; the physics_tracker\'s stance_foot_height)')
    ev.add_argument('--mirror', choices=('all', 'encoder', 'none'),
                    help='also run the networks on each window\'s mirror image and average the two answers: '
                         'all (the encoder\'s Gaussians and the denoiser\'s predictions; the default), encoder or none '
                         '(the node\'s mirror)')
    ev.add_argument('--cameras', default='users', choices=('users', 'tripod', 'handheld', 'elevated', 'low', 'classic'),
                    help='synthetic cameras: users\' cameras of every kind (portrait and landscape, 480p to 4K, '
                    '20 to 90 degrees), one kind of viewpoint, or classic (640x480, 45 to 75 degrees, 0.5 to 2 m '
                    'high; the cameras of the earlier tables) (default users)')
    ev.add_argument('--fps', type=float, default=30.0,
                    help='camera frame rate of the synthetic input: other than the data set\'s 30, the truth is '
                         'interpolated to it and the estimator resamples the input to its 30 Hz (default 30)')
    ev.add_argument('--seed', type=int, default=0, help='seed of cameras, detector errors and sampling (default 0)')
    ev.add_argument('--workers', type=int, default=2, help='processes (default 2)')
    ev.add_argument('--no-progress', action='store_true', help='no progress bars')
    ev.set_defaults(func=cmd_eval)
