"""The ``physguide`` command line.

    physguide run --config graph.yaml [--processes] [--param node.name=value ...]
    physguide bag play <bag> [--rate R] [--loop] [--start-offset S]
    physguide bag record -o <bag> [--storage mcap|sqlite3] <topics...>
    physguide bag info <bag>
    physguide bag from-video <video> -o <bag> [--fps F] [--camera-info yaml | --fov deg] [--keypoints]
    physguide data build --mocap <dir> --out <dir> [--json report.json]
    physguide data synth --clip <id> --out <bag>
    physguide data show <clip> [--robot g1]
    physguide export --bag <bag> [--bvh out.bvh] [--robot-csv out.csv]
    physguide bench dds [--json out.json]
    physguide bench tracker [--json out.json]
    physguide bench retarget [--json out.json]
    physguide demo [--out DIR]

Every subcommand has ``--help``. ROS processes started from here use the
loopback-only networking defaults of :mod:`physguide_bringup.rosenv`.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import yaml

from . import rosenv


def _err(prog: str, msg: str, code: int = 1) -> int:
    print(f'{prog}: error: {msg}', file=sys.stderr, flush=True)
    return code


def _write_json(path: str, obj, label: str) -> None:
    import json
    Path(path).parent.mkdir(parents=True, exist_ok=True)
    with open(path, 'w') as f:
        json.dump(obj, f, indent=1)
    print(f'{label}: {path}')


def _parse_override(text: str) -> tuple[str, object]:
    key, sep, value = text.partition('=')
    if not sep:
        raise argparse.ArgumentTypeError(f'expected <node>.<parameter>=<value>, got {text!r}')
    try:
        parsed = yaml.safe_load(value) if value else ''
    except yaml.YAMLError:
        parsed = value
    return key.rstrip(':'), parsed


# --- run -------------------------------------------------------------------------

def cmd_run(args) -> int:
    from .graph import GraphConfigError, load_graph
    from .registry import NODES
    from .runner import EXIT_BAD_CONFIG, run_in_process, run_processes
    if args.list:
        for spec in NODES.values():
            print(f'{spec.executable:<18} {spec.package:<22} {spec.summary}')
        return 0
    if not args.config:
        return _err('physguide run', 'give --config <graph.yaml> (or --list)', EXIT_BAD_CONFIG)
    try:
        graph = load_graph(args.config).with_overrides(dict(args.param))
    except GraphConfigError as err:
        return _err('physguide run', str(err), EXIT_BAD_CONFIG)
    print(f'[physguide run] graph {graph.name!r}: {len(graph.nodes)} nodes, '
          f'{"one process per node" if args.processes else "one process"}; {rosenv.describe()}',
          file=sys.stderr, flush=True)
    return run_processes(graph) if args.processes else run_in_process(graph, args.threads)


# --- bag -------------------------------------------------------------------------

def cmd_bag_info(args) -> int:
    from .bagio import BagError, bag_info
    try:
        print(bag_info(args.bag).format())
    except BagError as err:
        return _err('physguide bag info', str(err))
    return 0


def cmd_bag_play(args) -> int:
    from rclpy.parameter import Parameter

    from .nodes._main import run_standalone
    from .nodes.bag_player import BagPlayerNode
    params = {
        'bag': str(args.bag), 'rate': float(args.rate), 'loop': bool(args.loop),
        'start_offset': float(args.start_offset), 'publish_clock': not args.no_clock,
        'wait_for_subscribers': bool(args.wait_for_subscribers),
        'start_delay': float(args.start_delay),
    }
    if args.topics:
        params['topics'] = list(args.topics)
    return run_standalone(BagPlayerNode, label='physguide bag play: error',
                          parameter_overrides=[Parameter(k, value=v) for k, v in params.items()])


def cmd_bag_record(args) -> int:
    from rclpy.parameter import Parameter

    from .nodes._main import run_standalone
    from .nodes.bag_recorder import BagRecorderNode
    params = {'output': str(args.output), 'topics': list(args.topics),
              'storage': 'sqlite3' if args.sqlite3 else args.storage,
              'max_messages': int(args.max_messages)}
    return run_standalone(BagRecorderNode, label='physguide bag record: error',
                          parameter_overrides=[Parameter(k, value=v) for k, v in params.items()])


def cmd_bag_from_video(args) -> int:
    from .bagio import BagError
    from .videobag import VideoBagError, VideoBagInterrupted, load_camera_yaml, write_video_bag
    prog = 'physguide bag from-video'
    try:
        camera = load_camera_yaml(args.camera_info) if args.camera_info else None
        s = write_video_bag(args.video, args.output, fps=args.fps, camera=camera, fov_deg=args.fov,
                            keypoints=args.keypoints, max_frames=args.max_frames, storage=args.storage,
                            frame_id=args.frame_id, start_s=args.start, progress=not args.no_progress)
    except VideoBagInterrupted as err:
        return _err(prog, str(err), err.exit_code)
    except (VideoBagError, BagError) as err:
        return _err(prog, str(err))
    except Exception as err:  # noqa: BLE001 - the detector or the video library failing: one line
        return _err(prog, f'{type(err).__name__}: {err}')
    topics = '/image, /camera_info' + (f', /keypoints ({s["with_person"]} with a person)' if s['keypoints'] else '')
    print(f'wrote {s["out"]}: {s["frames"]} frames of {s["width"]}x{s["height"]} over {s["duration_s"]:.3f} s '
          f'({s["fps"]:.2f} fps), fx {s["fx"]:.1f} px; topics {topics}')
    return 0


# --- demo ------------------------------------------------------------------------

def cmd_demo(args) -> int:
    from .demo import run_demo
    return run_demo(out_dir=args.out, processes=args.processes, sample=args.sample, body=args.body)


# --- data ------------------------------------------------------------------------

def _default_mocap() -> str | None:
    from physguide_physics.datadir import default_mocap_dir
    d = default_mocap_dir()
    return str(d) if d is not None else None


def _skip_line(msg: str) -> None:
    print(msg, file=sys.stderr, flush=True)


def cmd_data_build(args) -> int:
    from physguide_physics.dataset import build, format_report
    from physguide_physics.mocap.clip import MocapError
    mocap = args.mocap or _default_mocap()
    if not mocap:
        return _err('physguide data build', 'give --mocap <dir of BVH / ASF-AMC / FBX files> (no '
                    '../shared/data/mocap or $PHYSGUIDE_DATA/mocap here)', 2)
    try:
        report = build(mocap, args.out, progress=not args.no_progress, only=args.only, unit=args.unit, up=args.up,
                       workers=args.workers, log=_skip_line)
    except MocapError as err:
        return _err('physguide data build', str(err))
    print(format_report(report, clips=not args.summary))
    if args.json:
        _write_json(args.json, report, 'report')
    if not report['clips']:
        return _err('physguide data build', f'nothing built: all {len(report["failed"])} files failed (reasons above)')
    print(f'data set: {args.out} (index.json, clips/, bodies/)')
    return 0


def cmd_data_synth(args) -> int:
    from .bagio import BagError
    from .datatools import DataToolError, resolve_clip, write_synth_bag
    try:
        summary = write_synth_bag(resolve_clip(args.clip, args.data), args.data, args.out, seed=args.seed,
                                  storage=args.storage)
    except (DataToolError, BagError) as err:
        return _err('physguide data synth', str(err))
    print(f'wrote {args.out}: {summary["frames"]} frames ({summary["dropped"]} dropped detections), '
          f'camera at {summary["camera"]["position"]} m, fx {summary["camera"]["fx"]} px, seed {summary["seed"]}')
    return 0


def cmd_data_show(args) -> int:
    from physguide_physics.robot.mapping import RobotRetargetError

    from .datatools import DataToolError, resolve_clip, show_clip, show_robot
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
        return _err('physguide data show', str(err))
    for f in files:
        print(f)
    return 0


# --- export ----------------------------------------------------------------------

def cmd_export(args) -> int:
    from physguide_physics.humanoid import HumanoidError, build_humanoid
    from physguide_physics.mocap.clip import MocapError
    from physguide_physics.robot.mapping import RobotRetargetError

    from .bagio import BagError
    from .export import ExportError, choose_body, export_run
    if not args.bvh and not args.robot_csv:
        return _err('physguide export', 'give --bvh and/or --robot-csv', 2)
    try:
        dims = choose_body(args.bag, args.body, args.height)
        lines = export_run(args.bag, build_humanoid(dims), bvh=args.bvh, robot_csv=args.robot_csv,
                           robot=args.robot, model=args.robot_model, retarget=args.retarget)
    except (ExportError, BagError, MocapError, RobotRetargetError, HumanoidError, OSError) as err:
        return _err('physguide export', str(err))
    for line in lines:
        print(line)
    return 0


# --- bench -----------------------------------------------------------------------

def cmd_bench_tracker(args) -> int:
    from physguide_physics.bench_tracker import CONDITIONS, format_table, run
    conds = args.conditions or list(CONDITIONS)
    try:
        result = run(args.data, conds, clips=args.clips, progress=not args.no_progress)
    except (FileNotFoundError, ValueError) as err:
        return _err('physguide bench tracker', str(err))
    print(format_table(result))
    if args.json:
        _write_json(args.json, result, 'wrote')
    return 0


def cmd_bench_retarget(args) -> int:
    from physguide_physics.robot.bench import format_table, run
    from physguide_physics.robot.mapping import RobotRetargetError
    from physguide_physics.robot.retarget import RetargetConfig
    try:
        result = run(args.data, args.robots, clips=args.clips, progress=not args.no_progress,
                     config=RetargetConfig(iterations=args.iterations))
    except (FileNotFoundError, RobotRetargetError) as err:
        return _err('physguide bench retarget', str(err))
    print(format_table(result))
    if args.json:
        _write_json(args.json, result, 'wrote')
    return 0


def cmd_bench_dds(args) -> int:
    from .bench_dds import run_bench
    return run_bench(count=args.count, rate=args.rate, json_path=args.json)


def _data_or_error(path: str, command: str):
    from pathlib import Path
    if not (Path(path) / 'index.json').is_file():
        return _err(command, f'{path}/index.json not found: run `physguide data build --out {path}` first')
    return None


def _training_extras(command: str) -> int | None:
    """torch and onnx, installed from requirements/train.txt on first use; None when present,
    else the exit code (with one line saying what to do)."""
    import importlib.util
    import subprocess
    if all(importlib.util.find_spec(m) is not None for m in ('torch', 'onnx')):
        return None
    req = Path(__file__).resolve().parents[2] / 'requirements' / 'train.txt'
    if not req.is_file():
        return _err(command, 'training needs torch and onnx (not needed to run the graph): pip install '
                    'torch==2.13.0 onnx==1.17.0')
    print(f'{command}: installing the training extras first (torch, onnx from {req})', file=sys.stderr, flush=True)
    res = subprocess.run([sys.executable, '-m', 'pip', 'install', '--disable-pip-version-check', '-r', str(req)])
    if res.returncode != 0:
        return _err(command, f'could not install the training extras (pip install -r {req} failed)')
    importlib.invalidate_caches()
    return None


def cmd_train_encoder(args) -> int:
    missing = _training_extras('physguide train encoder')
    if missing is not None:
        return missing
    from physguide_perception.training import EncoderTrainConfig, TrainingError, train_encoder
    bad = _data_or_error(args.data, 'physguide train encoder')
    if bad is not None:
        return bad
    cfg = EncoderTrainConfig(epochs=args.epochs, seed=args.seed, max_clips=args.max_clips,
                             window_stride=args.window_stride)
    try:
        s = train_encoder(args.data, args.out, cfg, progress=not args.no_progress)
    except TrainingError as err:
        return _err('physguide train encoder', str(err))
    f = s['final']
    print(f'encoder: {s["train_clips"]} clips, {s["train_windows"]} windows of {cfg.window} frames, '
          f'{cfg.epochs} epochs in {s["seconds"]:.0f} s; loss {s["first"]["train_total"]:.3f} -> '
          f'{f["train_total"]:.3f}; validation pelvis-aligned joint error {f["val_mpjpe_mm"]:.1f} mm. '
          f'Wrote {args.out}/encoder.pt, encoder.json, encoder_log.csv, encoder_loss.png')
    return 0


def cmd_train_denoiser(args) -> int:
    missing = _training_extras('physguide train denoiser')
    if missing is not None:
        return missing
    from physguide_perception.training import DenoiserTrainConfig, TrainingError, train_denoiser
    bad = _data_or_error(args.data, 'physguide train denoiser')
    if bad is not None:
        return bad
    cfg = DenoiserTrainConfig(epochs=args.epochs, seed=args.seed, max_clips=args.max_clips,
                              cache_windows=args.cache_windows, workers=args.workers)
    try:
        s = train_denoiser(args.data, args.out, cfg, progress=not args.no_progress)
    except TrainingError as err:
        return _err('physguide train denoiser', str(err))
    f = s['final']
    print(f'denoiser: {s["cache_windows"]} rolled-out windows after epoch {s["rollout_epoch"]} '
          f'({100 * s["cache_success_rate"]:.1f} % of frames tracked, {s["cache_seconds"]:.0f} s), {cfg.epochs} epochs, {s["seconds"]:.0f} s in all; loss '
          f'{s["first"]["train_total"]:.3f} -> {f["train_total"]:.3f}; validation joint error '
          f'{f["val_mpjpe_mm"]:.1f} mm. Wrote {args.out}/denoiser.pt, denoiser.json, denoiser_log.csv, '
          f'denoiser_loss.png')
    return 0


def cmd_train_export(args) -> int:
    missing = _training_extras('physguide train export')
    if missing is not None:
        return missing
    from physguide_perception.export import export, parity
    from physguide_perception.training import TrainingError
    try:
        meta = export(args.models, args.out)
        diff = parity(args.models, args.out)
    except TrainingError as err:
        return _err('physguide train export', str(err))
    sizes = {k: (Path(args.out) / k).stat().st_size / 1e6 for k in meta['files']}
    print(f'wrote {args.out}/model.json, ' + ', '.join(f'{k} ({v:.2f} MB)' for k, v in sizes.items()))
    print('torch vs onnxruntime, max abs difference: ' + ', '.join(f'{k} {v:.2e}' for k, v in diff.items()))
    return 0 if max(diff.values()) <= 1e-4 else _err('physguide train export', 'parity check failed (> 1e-4)')


def cmd_eval(args) -> int:
    from dataclasses import replace

    from physguide_perception.evaluate import ablation_rows, evaluate, format_table
    from physguide_perception.sampling import EstimatorConfig
    try:
        base = replace(EstimatorConfig(), **{k: v for k, v in (('stride', args.stride), ('lookahead', args.lookahead),
                                                                ('min_frames', args.min_frames),
                                                                ('min_keypoints', args.min_keypoints),
                                                                ('smooth', args.smooth),
                                                                ('smooth_root', args.smooth_root)) if v is not None})
        base.validate()
    except ValueError as err:
        return _err('physguide eval', str(err))
    data = args.data
    if args.mocap:
        from physguide_physics.dataset import build
        from physguide_physics.mocap.clip import MocapError
        data = args.work
        try:
            built = build(args.mocap, data, progress=not args.no_progress, log=_skip_line)
        except (MocapError, OSError, ValueError) as err:
            return _err('physguide eval', f'{args.mocap}: {err}')
        if not built['clips']:
            return _err('physguide eval', f'{args.mocap}: no clip could be built: all {len(built["failed"])} '
                        'files failed (reasons above)')
        if built['failed']:
            print(f'physguide eval: {len(built["failed"])} of {len(built["failed"]) + len(built["clips"])} files '
                  'skipped (reasons above)', file=sys.stderr)
        split = 'all'
    else:
        split = args.split
        bad = _data_or_error(data, 'physguide eval')
        if bad is not None:
            return bad
    rows = ablation_rows(args.best_s, base)
    if args.rows:
        rows = [r for r in rows if any(k in r.name for k in args.rows)]
    try:
        report = evaluate(data, split, rows, seed=args.seed, models_dir=args.models, workers=args.workers,
                          clips=args.clips, progress=not args.no_progress, plots=args.plots)
    except ValueError as err:
        return _err('physguide eval', str(err))
    print(format_table(report))
    if args.plots:
        print(f'plots: {args.plots}/<clip>.png')
    if args.json:
        _write_json(args.json, report, 'wrote')
    return 0


def cmd_bench_graph(args) -> int:
    from .bench_graph import run_bench
    extra = {}
    for item in args.set or []:
        key, _, value = item.partition('=')
        extra[key] = yaml.safe_load(value)
    try:
        return run_bench(args.bag, args.body, args.fast_rate, args.late_ms, args.json, extra, args.video,
                         not args.no_images)
    except RuntimeError as err:
        return _err('physguide bench graph', str(err))


def cmd_bench_soak(args) -> int:
    from pathlib import Path as _P

    from .bench_graph import SAMPLE, SAMPLE_BODY, run_soak
    bag = _P(args.bag) if args.bag else SAMPLE
    body = _P(args.body) if args.body else SAMPLE_BODY
    try:
        return run_soak(bag, body, args.minutes, args.rate, args.json)
    except RuntimeError as err:
        return _err('physguide bench soak', str(err))


def _group(sub, name: str, help_text: str, description: str, metavar: str):
    """A subcommand that has subcommands of its own (bag, bench, data)."""
    parser = sub.add_parser(name, help=help_text, description=description)
    children = parser.add_subparsers(dest=f'{name}_command', metavar=metavar)
    children.required = True
    return children


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog='physguide',
        description='physguide: physically plausible 3D human motion from 2D keypoints, as ROS 2 nodes.')
    sub = p.add_subparsers(dest='command', metavar='<command>')
    sub.required = True

    r = sub.add_parser('run', help='start a node graph from a graph YAML file',
                       description='Start the node graph described by a graph YAML (the file the launch '
                                   'files read). Exit 0 on SIGINT/SIGTERM or when the nodes listed in '
                                   'graph.stop_when_finished are done; 1 if a node fails; 2 for a bad file.')
    r.add_argument('--config', '-c', help='graph YAML (see physguide_bringup/config/*.yaml)')
    r.add_argument('--processes', action='store_true',
                   help='run each node in its own OS process (default: one process, multi-threaded executor)')
    r.add_argument('--threads', type=int, default=None,
                   help='executor threads in one-process mode (default: rclpy chooses)')
    r.add_argument('--param', '-p', action='append', default=[], type=_parse_override,
                   metavar='NODE.PARAM=VALUE', help='override a node parameter (YAML value), repeatable')
    r.add_argument('--list', action='store_true', help='list the node executables a graph may use')
    r.set_defaults(func=cmd_run)

    bsub = _group(sub, 'bag', 'play, record and inspect rosbag2 bags',
                  'rosbag2 bags (MCAP or sqlite3) without a ROS install.', '<bag command>')

    play = bsub.add_parser('play', help='publish a bag with its original stamps and /clock',
                           description='Publish every message of a bag as recorded (original bytes and '
                                       'stamps), paced by its recording times, and publish /clock.')
    play.add_argument('bag', help='bag directory')
    play.add_argument('--rate', '-r', type=float, default=1.0, help='speed factor (default 1.0)')
    play.add_argument('--loop', '-l', action='store_true', help='play again from the start at the end')
    play.add_argument('--start-offset', type=float, default=0.0, metavar='SECONDS',
                      help='skip this many seconds from the start of the bag')
    play.add_argument('--topics', nargs='+', help='play only these topics')
    play.add_argument('--no-clock', action='store_true', help='do not publish /clock')
    play.add_argument('--wait-for-subscribers', action='store_true',
                      help='wait (up to 10 s) until every topic has a subscriber before playing')
    play.add_argument('--start-delay', type=float, default=0.0, metavar='SECONDS',
                      help='wait this long before playing')
    play.set_defaults(func=cmd_bag_play)

    rec = bsub.add_parser('record', help='record topics to a new bag (MCAP by default)',
                          description='Record topics until Ctrl-C (or --max-messages). Topics are '
                                      'subscribed when their publishers appear.')
    rec.add_argument('topics', nargs='+', help='topics to record')
    rec.add_argument('--output', '-o', required=True, help='bag directory to create')
    rec.add_argument('--storage', '-s', choices=('mcap', 'sqlite3'), default='mcap',
                     help='storage format (default mcap)')
    rec.add_argument('--sqlite3', action='store_true', help='same as --storage sqlite3')
    rec.add_argument('--max-messages', type=int, default=0,
                     help='stop after this many messages in total (default: no limit)')
    rec.set_defaults(func=cmd_bag_record)

    info = bsub.add_parser('info', help='summarise a bag; checks that every message is readable',
                           description='Print storage, duration, message counts and types per topic. '
                                       'Exit 1 with a clear message for a missing, truncated or corrupt bag.')
    info.add_argument('bag', help='bag directory')
    info.set_defaults(func=cmd_bag_info)

    fv = bsub.add_parser('from-video', help='a video file as a bag of image and camera_info (and keypoints)',
                         description='Decode a video with OpenCV and write every frame as /image '
                                     '(sensor_msgs/Image, rgb8) and /camera_info (sensor_msgs/CameraInfo), and with '
                                     '--keypoints also /keypoints (physguide_msgs/Keypoints2D, COCO-17, from the '
                                     'keypoint_detector\'s MediaPipe model; empty when nobody is seen). Stamps are '
                                     'the video\'s frame times from --start (the first frame at --start); where the '
                                     'file has none, frame index / frame rate. Exit 1 with one line for a missing '
                                     'or unreadable video or a bad camera yaml.',
                         epilog='An uncompressed 640x480 rgb8 frame takes 0.9 MB in the bag: 30 s at 30 fps is '
                                'about 830 MB; use --max-frames for a short sample.')
    fv.add_argument('video', help='video file (anything OpenCV\'s FFmpeg reads: mp4, avi, mkv, mov, ...)')
    fv.add_argument('--output', '-o', required=True, help='bag directory to create')
    fv.add_argument('--fps', type=float, help='frame rate to stamp with (frame k at k / FPS); overrides the '
                    'file\'s frame times and rate, for files whose rate is missing or wrong')
    cam = fv.add_mutually_exclusive_group()
    cam.add_argument('--camera-info', metavar='YAML', help='ROS camera_info YAML for the video\'s resolution '
                     '(image_width, image_height, camera_matrix, distortion_model, distortion_coefficients, '
                     'rectification_matrix, projection_matrix), as camera_calibration writes it')
    cam.add_argument('--fov', type=float, default=60.0, metavar='DEG',
                     help='without --camera-info: a pinhole with this horizontal field of view, principal point '
                          'at the centre, no distortion (default 60)')
    fv.add_argument('--keypoints', action='store_true', help='also write /keypoints from the detector '
                    '(MediaPipe Pose in video mode, about 30 ms per 640x480 frame on one core)')
    fv.add_argument('--max-frames', type=int, default=0, metavar='N', help='stop after N frames (default: all)')
    fv.add_argument('--storage', '-s', choices=('mcap', 'sqlite3'), default='mcap', help='default mcap')
    fv.add_argument('--start', type=float, default=0.0, metavar='SECONDS',
                    help='stamp of the first frame, in seconds (default 0)')
    fv.add_argument('--frame-id', default='camera_optical', help='header frame_id (default camera_optical)')
    fv.add_argument('--no-progress', action='store_true', help='no progress bar')
    fv.set_defaults(func=cmd_bag_from_video)

    besub = _group(sub, 'bench', 'benchmarks (they print figures; tests check correctness)',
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
    bt.add_argument('--no-progress', action='store_true')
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
    br.add_argument('--no-progress', action='store_true')
    br.set_defaults(func=cmd_bench_retarget)

    bg = besub.add_parser('graph', help='the whole graph over DDS: fps, latency, drops, CPU per node',
                          description='Play a keypoint bag through bag_player -> motion_estimator <-> '
                                      'physics_tracker (one process per node) at 30 Hz and faster; a probe '
                                      'measures sustained fps, latency from input to joint_states (p50, p95, '
                                      'max), late and dropped frames, and CPU per node.',
                          epilog='JSON keys: bag, video, estimator (overrides), cases.{keypoints_30hz, keypoints_fast, '
                                 'images_30hz}: rate, offered_hz, '
                                 'frames_in, frames_out, no_pose, dropped, sustained_fps, latency_ms.{p50,p95,max}, late, '
                                 'cpu_percent.<node> (100 = one core).')
    bg.add_argument('--bag', help='keypoint bag with /keypoints, /camera_info, /ground_truth/camera_pose '
                                  '(default: the shipped sample)')
    bg.add_argument('--body', help='body JSON for --bag (default: the sample\'s)')
    bg.add_argument('--fast-rate', type=float, default=4.0, help='playback rate of the fast case (default 4)')
    bg.add_argument('--late-ms', type=float, default=200.0, help='latency counted as late (default 200 ms)')
    bg.add_argument('--set', nargs='+', metavar='PARAM=VALUE', help='motion_estimator parameters, e.g. guided=2')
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

    dsub = _group(sub, 'data', 'motion capture data: build the data set, synthetic bags, pictures',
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
    db.add_argument('--out', default='build/data', help='output directory (default build/data)')
    db.add_argument('--json', help='also write the report (per clip: frames, duration, errors) here')
    db.add_argument('--only', nargs='+', help='only clips whose id contains one of these strings')
    db.add_argument('--unit', type=float, help='metres per file unit for every file (default: from the file '
                    'where it says, else inferred from the body height)')
    db.add_argument('--up', choices=('+x', '-x', '+y', '-y', '+z', '-z'),
                    help='up axis of every file (default: inferred, the head is up)')
    db.add_argument('--no-progress', action='store_true', help='no progress bars')
    db.set_defaults(func=cmd_data_build)
    ds = dsub.add_parser('synth', help='synthetic keypoint bag of a built clip',
                         description='Project the clip\'s humanoid through a random camera (seeded), apply the '
                                     'detector-error model and write keypoints, camera_info and ground truth '
                                     '(ground_truth/motion, ground_truth/joint_states, ground_truth/camera_pose).')
    ds.add_argument('--clip', required=True, help='clip id (or a unique part of it, or its .npz)')
    ds.add_argument('--data', default='build/data', help='built data set (default build/data)')
    ds.add_argument('--out', '-o', required=True, help='bag directory to create')
    ds.add_argument('--seed', type=int, default=0, help='seed of camera and detector errors (default 0)')
    ds.add_argument('--storage', choices=('mcap', 'sqlite3'), default='mcap')
    ds.set_defaults(func=cmd_data_synth)
    dw = dsub.add_parser('show', help='draw a clip: mocap and humanoid side by side, foot contacts',
                         description='Write <out>.png (image strip: mocap skeleton and retargeted humanoid), '
                                     '<out>.mp4 (the whole clip) and <out>_feet.png (foot heights, contacts).')
    dw.add_argument('clip', help='clip id (or a unique part of it, or its .npz)')
    dw.add_argument('--data', default='build/data', help='built data set (default build/data)')
    dw.add_argument('--out', help='output path without extension (default <data>/show/<clip>)')
    dw.add_argument('--frames', type=int, default=6, help='frames in the image strip (default 6)')
    dw.add_argument('--no-video', action='store_true', help='skip the mp4')
    dw.add_argument('--robot', help='draw the humanoid beside this robot (g1, h1 or a mapping YAML), retargeted; '
                    'the feet plot then shows the robot\'s soles')
    dw.add_argument('--robot-model', help='robot MJCF for --robot (default: the mapping\'s, in the data folder)')
    dw.set_defaults(func=cmd_data_show)

    tsub = _group(sub, 'train', 'train the encoder and the denoiser, export them to ONNX',
                  'Train the latent-Gaussian encoder, then the physics-guided denoiser (the tracker in the loop), '
                  'on a built data set (physguide data build), and export both to ONNX with a parity check.',
                  '<train command>')
    te = tsub.add_parser('encoder', help='train the encoder (GRU over keypoint windows -> Gaussians over motion)',
                         description='Windows of the training split, observations re-drawn every epoch from random '
                                     'cameras and the detector-error model; losses: motion, shape, joints, '
                                     'reprojection, KL. Writes encoder.pt, encoder.json (configs, normalization, '
                                     'summary), encoder_log.csv and encoder_loss.png to --out.')
    td = tsub.add_parser('denoiser', help='train the denoiser (needs the encoder in --out)',
                         description='Trains F(x_t, t, c_t): first on unguided samples (observations re-drawn '
                                     'every epoch, x_t noised toward the encoder\'s Gaussians); after a third of '
                                     'the epochs the model rolls the reverse chain out on a cache of windows up to '
                                     'the guided step, the MuJoCo tracker follows those x_t once, and later epochs '
                                     'mix these guided samples with unguided ones. Writes denoiser.pt, '
                                     'denoiser.json, denoiser_log.csv and denoiser_loss.png to --out.')
    for t, epochs, seed in ((te, 40, 0), (td, 60, 1)):
        t.add_argument('--data', default='build/data', help='built data set (default build/data)')
        t.add_argument('--out', default='build/models', help='checkpoint folder (default build/models)')
        t.add_argument('--epochs', type=int, default=epochs, help=f'epochs (default {epochs})')
        t.add_argument('--seed', type=int, default=seed, help=f'seed (default {seed})')
        t.add_argument('--max-clips', type=int, default=0, help='use at most this many clips (0: all; smoke runs)')
        t.add_argument('--no-progress', action='store_true', help='no progress bars')
    te.add_argument('--window-stride', type=int, default=8, help='a training window every this many frames (default 8)')
    td.add_argument('--cache-windows', type=int, default=6000, help='rolled-out and tracked windows in the cache (default 6000; at most the '
                                                        'training windows)')
    td.add_argument('--workers', type=int, default=2, help='processes tracking the cache (default 2)')
    te.set_defaults(func=cmd_train_encoder)
    td.set_defaults(func=cmd_train_denoiser)
    tx = tsub.add_parser('export', help='export both networks to ONNX and check parity with torch',
                         description='Write encoder.onnx, denoiser.onnx and model.json to --out and compare '
                                     'torch and onnxruntime outputs on fixed inputs (fails above 1e-4).')
    tx.add_argument('--models', default='build/models', help='checkpoint folder (default build/models)')
    tx.add_argument('--out', default='physguide_perception/physguide_perception/models',
                    help='ONNX folder (default: the package\'s shipped models)')
    tx.set_defaults(func=cmd_train_export)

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
                               'floating (mm; e_s and skating mm/frame, accel mm/frame^2), success (0-1, NaN '
                               'without physics), fps, physics, steps, guided, gradient.')
    ev.add_argument('--split', default='test', choices=('train', 'val', 'test', 'all'), help='default test')
    ev.add_argument('--data', default='build/data', help='built data set (default build/data)')
    ev.add_argument('--mocap', help='a folder of BVH / ASF-AMC files to build (into --work) and score instead')
    ev.add_argument('--work', default='build/eval_data', help='where --mocap is built (default build/eval_data)')
    ev.add_argument('--models', help='ONNX model folder (default: the shipped models)')
    ev.add_argument('--json', help='also write the report to this JSON file')
    ev.add_argument('--plots', help='folder for per-clip plots (foot heights and contacts, joint error)')
    ev.add_argument('--rows', nargs='+', help='only rows whose name contains one of these')
    ev.add_argument('--clips', nargs='+', help='only clips whose id contains one of these')
    ev.add_argument('--best-s', type=int, default=1, help='s for the no-gradient and T rows (default 1)')
    ev.add_argument('--stride', type=int, help='estimator stride in every row (default: the node\'s, 2)')
    ev.add_argument('--lookahead', type=int, help='estimator look-ahead in every row (default: the node\'s, 2)')
    ev.add_argument('--min-frames', type=int, help='frames before the first estimate of a track (default 8)')
    ev.add_argument('--min-keypoints', type=int, help='keypoints a detection needs to count (default 8)')
    ev.add_argument('--smooth', type=float, help='smoothing of joint angles, frames (default 2)')
    ev.add_argument('--smooth-root', type=float, help='smoothing of the root position, frames (default 8)')
    ev.add_argument('--seed', type=int, default=0, help='seed of cameras, detector errors and sampling (default 0)')
    ev.add_argument('--workers', type=int, default=2, help='processes (default 2)')
    ev.add_argument('--no-progress', action='store_true')
    ev.set_defaults(func=cmd_eval)

    ex = sub.add_parser('export', help='a recorded run as BVH (simulated human) and CSV (robot joint angles)',
                        description='Read a recorded run (a bag with the physics_tracker\'s /joint_states, '
                                    '/root_pose and /contacts, and /robot/joint_states when the robot_retargeter '
                                    'ran) and write the simulated human motion as BVH (Y up, cm, our skeleton) '
                                    'and the robot motion as CSV (time, stamp_ns, base pose, one column per '
                                    'joint in rad): recorded robot commands when the bag has them, else the '
                                    'human motion retargeted onto --robot.')
    ex.add_argument('--bag', required=True, help='recorded run (bag directory)')
    ex.add_argument('--bvh', help='BVH file to write')
    ex.add_argument('--robot-csv', help='CSV file of robot joint angles to write')
    ex.add_argument('--robot', default='g1', help='robot for --robot-csv when retargeting (g1, h1 or a mapping YAML)')
    ex.add_argument('--robot-model', help='robot MJCF (default: the mapping\'s, in the data folder)')
    ex.add_argument('--retarget', action='store_true', help='retarget even when the bag has /robot/joint_states')
    ex.add_argument('--body', help='human body JSON (bodies/<id>.json) the run used (default: the body recorded '
                    'in the bag, /body; a different one is refused)')
    ex.add_argument('--height', type=float, help='the run used the standard body of this height (m); for bags '
                    'without /body')
    ex.set_defaults(func=cmd_export)

    d = sub.add_parser('demo', help='run the main job on the embedded sample input',
                       description='Play the shipped sample (a synthetic keypoint bag of a held-out walk, with '
                                   'camera_info, the camera pose and ground truth) through the whole graph '
                                   '(motion_estimator and physics_tracker) with physguide run, record the outputs '
                                   'and write an overlay video, a rendering of the simulated humanoid and plots of '
                                   'contacts and joint error; print a summary.')
    d.add_argument('--out', default='build/demo', help='output directory (default build/demo)')
    d.add_argument('--processes', action='store_true', help='one process per node')
    d.add_argument('--sample', help='another keypoint bag with /keypoints, /camera_info, /ground_truth/camera_pose '
                                    'and /ground_truth/motion (physguide data synth writes such bags)')
    d.add_argument('--body', help='body JSON for --sample (bodies/<id>.json of physguide data build)')
    d.set_defaults(func=cmd_demo)
    return p


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    rosenv.apply_network_defaults()
    try:
        code = int(args.func(args) or 0)
        sys.stdout.flush()
        return code
    except KeyboardInterrupt:
        return 0
    except BrokenPipeError:
        # the reader of our output went away (`physguide bag info X | head -1`): end quietly
        import os
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
        return 0


if __name__ == '__main__':
    raise SystemExit(main())
