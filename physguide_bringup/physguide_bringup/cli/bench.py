"""``physguide bench dds | tracker | retarget | graph | soak``: benchmarks (they print figures)."""

from __future__ import annotations

import yaml

from .common import add_group, error, write_json


def cmd_bench_tracker(args) -> int:
    from physguide_physics.bench_tracker import CONDITIONS, format_table, run
    conds = args.conditions or list(CONDITIONS)
    try:
        result = run(args.data, conds, clips=args.clips, progress=not args.no_progress)
    except (FileNotFoundError, ValueError) as err:
        return error('physguide bench tracker', str(err))
    print(format_table(result))
    if args.json:
        write_json(args.json, result, 'wrote')
    return 0


def cmd_bench_retarget(args) -> int:
    from physguide_physics.robot.bench import format_table, run
    from physguide_physics.robot.mapping import RobotRetargetError
    from physguide_physics.robot.retarget import RetargetConfig
    try:
        result = run(args.data, args.robots, clips=args.clips, progress=not args.no_progress,
                     config=RetargetConfig(iterations=args.iterations))
    except (FileNotFoundError, RobotRetargetError) as err:
        return error('physguide bench retarget', str(err))
    print(format_table(result))
    if args.json:
        write_json(args.json, result, 'wrote')
    return 0


def cmd_bench_dds(args) -> int:
    from ..bench_dds import run_bench
    return run_bench(count=args.count, rate=args.rate, json_path=args.json)


def cmd_bench_graph(args) -> int:
    from ..bench_graph import run_bench, split_overrides
    extra = {}
    for item in args.set or []:
        key, eq, value = item.partition('=')
        if not eq or not key:
            return error('physguide bench graph', f'--set {item}: expected PARAM=VALUE or NODE.PARAM=VALUE')
        extra[key] = yaml.safe_load(value)
    try:
        split_overrides(extra)
    except ValueError as err:
        return error('physguide bench graph', f'--set {err}')
    try:
        return run_bench(args.bag, args.body, args.fast_rate, args.late_ms, args.json, extra, args.video,
                         not args.no_images)
    except RuntimeError as err:
        return error('physguide bench graph', str(err))


def cmd_bench_soak(args) -> int:
    from pathlib import Path as _P

    from ..bench_graph import SAMPLE, SAMPLE_BODY, run_soak
    bag = _P(args.bag) if args.bag else SAMPLE
    body = _P(args.body) if args.body else SAMPLE_BODY
    try:
        return run_soak(bag, body, args.minutes, args.rate, args.json)
    except RuntimeError as err:
        return error('physguide bench soak', str(err))


def add_arguments(sub) -> None:
    """Register the bench command(s) on the ``physguide`` subparsers."""
    besub = add_group(sub, 'bench', 'benchmarks (they print figures; tests check correctness)',
                   'Benchmarks of the stack. Each is bounded in count and time and talks over loopback only.',
                   '<benchmark>')
    dds = besub.add_parser('dds', help='cross-process latency and loss: shipped DDS profile vs defaults',
                           description='Publish keypoints (reliable) and 640x480 rgb8 images (best effort) '
                                       'from one process to another at a fixed rate, with the shipped '
                                       'Fast DDS profile and with Fast DDS defaults; print received counts '
                                       'and latency percentiles.')
    dds.add_argument('--count', type=int, default=150, help='messages per case (default 150)')
    dds.add_argument('--rate', type=float, default=30.0, help='publish rate in Hz (default 30)')
    dds.add_argument('--json', help='also write the figures to this JSON file')
    dds.set_defaults(func=cmd_bench_dds)

    bt = besub.add_parser('tracker', help='physics tracker on the test split: clean and perturbed references',
                          description='Track every test-split clip of a built data set with clean references '
                                      'and with references perturbed as a kinematic estimator errs; print '
                                      'success, tracking error and physical plausibility for the reference and '
                                      'the simulated motion, and the speed. Run physguide data build first.',
                          epilog='JSON keys: clips (ids); config (TrackerConfig fields); conditions.<name>: '
                                 'frames, reference.{success, tracking_error_mm, foot_skating_mm, '
                                 'penetration_mm, max_penetration_mm, floating_mm}, simulated.{same keys}; '
                                 'speed: simulated_seconds_per_wall_second, tracker_over_raw_mj_step, mj_steps, '
                                 'tracker_wall_s, raw_mj_step_wall_s. Lengths in mm; tracking error against '
                                 'the clean reference; skating in mm per frame while in contact.')
    bt.add_argument('--data', default='build/data', help='built data set (default build/data)')
    bt.add_argument('--json', help='also write the figures to this JSON file')
    bt.add_argument('--conditions', nargs='+', help='subset of: clean angle_noise jitter height+5 height-5 '
                    'height+10 height-10 foot_sliding')
    bt.add_argument('--clips', nargs='+', help='only test clips whose id contains one of these')
    bt.add_argument('--no-progress', action='store_true', help='no progress bars')
    bt.set_defaults(func=cmd_bench_tracker)

    br = besub.add_parser('retarget', help='robot retargeting (G1, H1) of the test split\'s ground-truth motion',
                          description='Retarget every test-split clip of a built data set (the humanoid motion and '
                                      'its contact labels) onto each robot, frame by frame as the robot_retargeter '
                                      'node does, and print effector error, foot sliding during stance, limit '
                                      'violations and solve time. Run physguide data build first.',
                          epilog='JSON keys: clips; config (RetargetConfig fields); scales.<robot>/<body>.{leg, arm}; '
                                 'robots.<robot>: model, joints, frames, effector_error_mm.{feet_mean, feet_p95, '
                                 'hands_mean, hands_p95}, foot_sliding.{mean_mm_per_frame, max_mm_per_frame, '
                                 'stance_drift_max_mm, stance_drift_p95_mm_worst_clip, and the same with filtered_ '
                                 '(after the safety stage)}, limit_violations, velocity_violations, nan_frames, '
                                 'pin_fallback_frames, solve_ms.{p50, p95, max, first_frame_ms_mean}, fps.')
    br.add_argument('--data', default='build/data', help='built data set (default build/data)')
    br.add_argument('--robots', nargs='+', default=['g1', 'h1'],
                    help='shipped robot names or mapping YAML files (default: g1 h1)')
    br.add_argument('--clips', nargs='+', help='only test clips whose id contains one of these')
    br.add_argument('--iterations', type=int, default=3, help='QP steps per frame (default 3)')
    br.add_argument('--json', help='also write the figures to this JSON file')
    br.add_argument('--no-progress', action='store_true', help='no progress bars')
    br.set_defaults(func=cmd_bench_retarget)

    bg = besub.add_parser('graph', help='the whole graph over DDS: fps, latency, drops, CPU per node',
                          description='Play a keypoint bag through bag_player -> motion_estimator <-> '
                                      'physics_tracker (one process per node) at 30 Hz, as a 60 Hz stream (a '
                                      'frame interpolated between each two) and faster; then images through the '
                                      'detector at 640x480 and 1920x1080; a probe '
                                      'measures sustained fps, latency from input to joint_states (p50, p95, '
                                      'max), late and dropped frames, and CPU per node.',
                          epilog='JSON keys: bag, video, estimator and tracker (their --set overrides), cases.{keypoints_30hz, keypoints_60hz, '
                                 'keypoints_fast, images_30hz, images_1080p_30hz}: rate, offered_hz, '
                                 'frames_in, frames_out, no_pose, dropped, sustained_fps, latency_ms.{p50,p95,max}, late, '
                                 'cpu_percent.<node> (100 = one core).')
    bg.add_argument('--bag', help='keypoint bag with /keypoints, /camera_info, /ground_truth/camera_pose '
                                  '(default: the shipped sample)')
    bg.add_argument('--body', help='body JSON for --bag (default: the sample\'s)')
    bg.add_argument('--fast-rate', type=float, default=4.0, help='playback rate of the fast case (default 4)')
    bg.add_argument('--late-ms', type=float, default=200.0, help='latency counted as late (default 200 ms)')
    bg.add_argument('--set', nargs='+', metavar='PARAM=VALUE',
                    help='parameters: PARAM=VALUE or motion_estimator.PARAM=VALUE the estimator\'s (e.g. guided=2), '
                         'physics_tracker.PARAM=VALUE the tracker\'s (e.g. physics_tracker.stance_foot=0)')
    bg.add_argument('--video', help='video for the image case (default: a generated one)')
    bg.add_argument('--no-images', action='store_true', help='skip the image case')
    bg.add_argument('--json', help='also write the figures to this JSON file')
    bg.set_defaults(func=cmd_bench_graph)

    bs = besub.add_parser('soak', help='bounded replay of a long input: memory growth and latency drift',
                          description='Repeat a keypoint bag (the person leaving for a second between '
                                      'repetitions) for --minutes of wall time at --rate x 30 Hz through the '
                                      'graph (one process per node); print latency per minute and the memory '
                                      'of each node process after the first minute and at the end.',
                          epilog='JSON keys: frames_in, frames_out, no_pose, dropped, rate, latency_per_minute[]: minute, '
                                 'frames, p50_ms, p95_ms, complete; latency_drift_ms (first to last complete minute); rss.<node>: after_1_min_mb, end_mb, '
                                 'growth_mb.')
    bs.add_argument('--bag', help='keypoint bag (default: the shipped sample)')
    bs.add_argument('--body', help='body JSON for --bag (default: the sample\'s)')
    bs.add_argument('--minutes', type=float, default=10.0, help='wall time of the replay (default 10)')
    bs.add_argument('--rate', type=float, default=2.0, help='playback rate, x 30 Hz (default 2: 60 Hz)')
    bs.add_argument('--json', help='also write the figures to this JSON file')
    bs.set_defaults(func=cmd_bench_soak)
