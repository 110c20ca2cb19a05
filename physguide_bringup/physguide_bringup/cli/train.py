"""``physguide train encoder | denoiser | export | import``: the networks (needs the training extras)."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from .common import add_group, check_stance_option, data_or_error, error


#: the training extras of a checkout (absent in an installed package: then pip instructions)
TRAIN_REQUIREMENTS = Path(__file__).resolve().parents[3] / 'requirements' / 'train.txt'


def training_extras(command: str) -> int | None:
    """torch and onnx, installed from requirements/train.txt on first use; None when present,
    else the exit code (with one line saying what to do)."""
    import importlib.util
    import subprocess
    if all(importlib.util.find_spec(m) is not None for m in ('torch', 'onnx')):
        return None
    req = TRAIN_REQUIREMENTS
    if not req.is_file():
        return error(command, 'training needs torch and onnx (not needed to run the graph): pip install '
                    'torch==2.13.0 onnx==1.17.0')
    print(f'{command}: installing the training extras first (torch, onnx from {req})', file=sys.stderr, flush=True)
    res = subprocess.run([sys.executable, '-m', 'pip', 'install', '--disable-pip-version-check', '-r', str(req)])
    if res.returncode != 0:
        return error(command, f'could not install the training extras (pip install -r {req} failed)')
    importlib.invalidate_caches()
    return None


def cmd_train_encoder(args) -> int:
    missing = training_extras('physguide train encoder')
    if missing is not None:
        return missing
    from physguide_perception.training import EncoderTrainConfig, TrainingError, train_encoder
    if args.window < 2:
        return error('physguide train encoder', f'need --window >= 2 frames (got {args.window})', code=2)
    bad = data_or_error(args.data, 'physguide train encoder')
    if bad is not None:
        return bad
    from physguide_physics.synth import camera_sampler
    cfg = EncoderTrainConfig(epochs=args.epochs, seed=args.seed, max_clips=args.max_clips, window=args.window,
                             window_stride=args.window_stride, windows_per_epoch=args.windows_per_epoch,
                             val_windows=args.val_windows, camera=camera_sampler(args.cameras),
                             landmark_rate=args.landmark_rate, init=args.init or '', lr=args.lr,
                             w_foot_height=args.w_foot_height, w_foot_vel=args.w_foot_vel, mirror=args.mirror)
    try:
        s = train_encoder(args.data, args.out, cfg, progress=not args.no_progress)
    except TrainingError as err:
        return error('physguide train encoder', str(err))
    f = s['final']
    print(f'encoder: {s["train_clips"]} clips, {s["train_windows"]} windows of {cfg.window} frames, '
          f'{cfg.epochs} epochs in {s["seconds"]:.0f} s; loss {s["first"]["train_total"]:.3f} -> '
          f'{f["train_total"]:.3f}; validation pelvis-aligned joint error {f["val_mpjpe_mm"]:.1f} mm. '
          f'Wrote {args.out}/encoder.pt, encoder.json, encoder_log.csv, encoder_loss.png')
    return 0


def cmd_train_denoiser(args) -> int:
    missing = training_extras('physguide train denoiser')
    if missing is not None:
        return missing
    from physguide_perception.models import DenoiserConfig
    from physguide_perception.training import DenoiserTrainConfig, TrainingError, train_denoiser
    width = DenoiserConfig.width if args.width is None else args.width
    try:
        dilations = (DenoiserConfig.dilations if args.dilations is None
                     else tuple(int(d) for d in args.dilations.split(',')))
    except ValueError:
        dilations = ()
    if args.window < 2:
        return error('physguide train denoiser', f'need --window >= 2 frames (got {args.window})', code=2)
    if width < 8 or not dilations or min(dilations) < 1:
        return error('physguide train denoiser', f'need --width >= 8 and --dilations as positive integers '
                     f'separated by commas (got --width {width} --dilations {args.dilations!r})', code=2)
    from physguide_physics.tracker import TrackerConfig
    try:
        check_stance_option('stance_foot', args.stance_foot)
    except ValueError as err:
        return error('physguide train denoiser', str(err), code=2)
    model_cfg = DenoiserConfig(width=width, dilations=dilations)
    bad = data_or_error(args.data, 'physguide train denoiser')
    if bad is not None:
        return bad
    from physguide_physics.synth import camera_sampler
    cfg = DenoiserTrainConfig(epochs=args.epochs, seed=args.seed, max_clips=args.max_clips, window=args.window,
                              cache_windows=args.cache_windows, workers=args.workers, val_windows=args.val_windows,
                              camera=camera_sampler(args.cameras), landmark_rate=args.landmark_rate,
                              w_foot_height=args.w_foot_height, w_foot_vel=args.w_foot_vel, mirror=args.mirror,
                              tracker=TrackerConfig(stance_foot=args.stance_foot))
    try:
        s = train_denoiser(args.data, args.out, cfg, model_cfg, progress=not args.no_progress)
    except TrainingError as err:
        return error('physguide train denoiser', str(err))
    f = s['final']
    after = ', '.join(str(e) for e in s['rollout_epochs']) or '-'
    print(f'denoiser: {s["cache_windows"]} rolled-out windows after epochs {after} (the last '
          f'{100 * s["cache_success_rate"]:.1f} % of frames tracked; {s["cache_seconds"]:.0f} s for all), {cfg.epochs} epochs, '
          f'{s["seconds"]:.0f} s in all; loss '
          f'{s["first"]["train_total"]:.3f} -> {f["train_total"]:.3f}; validation joint error '
          f'{f["val_mpjpe_mm"]:.1f} mm. Wrote {args.out}/denoiser.pt, denoiser.json, denoiser_log.csv, '
          f'denoiser_loss.png')
    return 0


def cmd_train_export(args) -> int:
    missing = training_extras('physguide train export')
    if missing is not None:
        return missing
    from physguide_perception.export import export, parity
    from physguide_perception.training import TrainingError
    try:
        meta = export(args.models, args.out)
        diff = parity(args.models, args.out)
    except TrainingError as err:
        return error('physguide train export', str(err))
    sizes = {k: (Path(args.out) / k).stat().st_size / 1e6 for k in meta['files']}
    print(f'wrote {args.out}/model.json, ' + ', '.join(f'{k} ({v:.2f} MB)' for k, v in sizes.items()))
    print('torch vs onnxruntime, max abs difference: ' + ', '.join(f'{k} {v:.2e}' for k, v in diff.items()))
    return 0 if max(diff.values()) <= 1e-4 else error('physguide train export', 'parity check failed (> 1e-4)')


def cmd_train_import(args) -> int:
    missing = training_extras('physguide train import')
    if missing is not None:
        return missing
    from physguide_perception.export import import_models
    from physguide_perception.training import TrainingError
    if args.models is None:
        from physguide_perception.runtime import DEFAULT_MODELS
        args.models = str(DEFAULT_MODELS)
    try:
        diff = import_models(args.models, args.out)
    except (TrainingError, OSError, KeyError) as err:
        return error('physguide train import', str(err))
    print(f'wrote {args.out}/encoder.pt, encoder.json, denoiser.pt, denoiser.json from {args.models}; '
          'torch vs onnxruntime, max abs difference: ' + ', '.join(f'{k} {v:.2e}' for k, v in diff.items()))
    return 0


def add_arguments(sub) -> None:
    """Register the train command(s) on the ``physguide`` subparsers."""
    tsub = add_group(sub, 'train', 'train the encoder and the denoiser, export them to ONNX',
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
    cameras = ('users', 'tripod', 'handheld', 'elevated', 'low', 'classic')    # synth.CAMERA_CHOICES
    for t, epochs, seed, n_val in ((te, 40, 0, 1024), (td, 40, 1, 512)):
        t.add_argument('--data', default='build/data', help='built data set (default build/data)')
        t.add_argument('--out', '-o', default='build/models', help='checkpoint folder (default build/models)')
        t.add_argument('--epochs', type=int, default=epochs, help=f'epochs (default {epochs})')
        t.add_argument('--seed', type=int, default=seed, help=f'seed (default {seed})')
        t.add_argument('--max-clips', type=int, default=0, help='use at most this many clips (0: all; smoke runs)')
        t.add_argument('--no-progress', action='store_true', help='no progress bars')
        t.add_argument('--cameras', choices=cameras, default='users',
                       help='synthetic cameras: users\' cameras of every kind (portrait and landscape, 480p to 4K, '
                       '20 to 90 degrees, tripod, hand-held, elevated, low), one kind, or classic (640x480, '
                       '45 to 75 degrees, 0.5 to 2 m high)')
        t.add_argument('--landmark-rate', type=float, default=0.5,
                       help='share of windows whose encoder input has the detector\'s 3D keypoints (synthetic, '
                       'synth.Landmark3DErrorModel; the rest are 2D alone; default 0.5)')
        t.add_argument('--w-foot-height', type=float, default=0.0,
                       help='weight of the stance feet\'s height over the pelvis (along the world\'s up) against the '
                       'truth\'s, in the frames the truth stands on them (1 / m^2; default 0: off)')
        t.add_argument('--w-foot-vel', type=float, default=0.0,
                       help='weight of the stance feet\'s velocity against the truth\'s there (1 / (m/frame)^2; '
                       'default 0: off)')
        t.add_argument('--mirror', action=argparse.BooleanOptionalAction, default=False,
                       help='also train on every clip\'s mirror twin (the motion reflected left to right on the '
                       'same body, its contact labels traded: twice the windows; default off: tried on validation, '
                       'no gain with the estimator\'s mirror averaging)')
        t.add_argument('--window', type=int, default=16,
                       help='frames per training window, H (default 16; the estimator\'s window should match: '
                       'the model records it)')
        t.add_argument('--val-windows', type=int, default=n_val,
                       help=f'validation windows, spread over the validation subjects (default {n_val}; 0: all)')
    te.add_argument('--windows-per-epoch', type=int, default=2048,
                    help='training windows drawn each epoch (default 2048; 0: all of them)')
    te.add_argument('--init', default=None,
                    help='start from this encoder checkpoint and its normalization (an encoder without the 3D-keypoint '
                    'input gets it, starting at zero weight: it begins as the old encoder)')
    te.add_argument('--lr', type=float, default=1e-3, help='learning rate (default 1e-3; lower for --init)')
    te.add_argument('--window-stride', type=int, default=8, help='a training window every this many frames (default 8)')
    td.add_argument('--cache-windows', type=int, default=6000, help='rolled-out and tracked windows in the cache (default 6000; at most the '
                                                        'training windows)')
    td.add_argument('--workers', type=int, default=2, help='processes tracking the cache (default 2)')
    td.add_argument('--stance-foot', type=float, default=0.0,
                    help='the ankle strategy of the tracker that tracks the rollouts (0..2; default 0: off, as '
                         'the shipped denoiser was trained; the physics_tracker\'s stance_foot, whose default is 1)')
    # the architecture's defaults are models.DenoiserConfig's (not imported here: it needs torch)
    td.add_argument('--width', type=int, default=None,
                    help='channels of the denoiser\'s temporal convolutions (default 192)')
    td.add_argument('--dilations', default=None,
                    help='the residual blocks\' temporal dilations, one block per entry, separated by commas '
                    '(default 1,2,4,1)')
    te.set_defaults(func=cmd_train_encoder)
    td.set_defaults(func=cmd_train_denoiser)
    tx = tsub.add_parser('export', help='export both networks to ONNX and check parity with torch',
                         description='Write encoder.onnx, denoiser.onnx and model.json to --out and compare '
                                     'torch and onnxruntime outputs on fixed inputs (fails above 1e-4).')
    tx.add_argument('--models', default='build/models', help='checkpoint folder (default build/models)')
    tx.add_argument('--out', default='physguide_perception/physguide_perception/models',
                    help='ONNX folder (default: the package\'s shipped models)')
    tx.set_defaults(func=cmd_train_export)
    ti = tsub.add_parser('import', help='the ONNX models back as torch checkpoints (to train on from them)',
                         description='Read encoder.onnx, denoiser.onnx and model.json (default: the package\'s '
                                     'shipped models) and write encoder.pt, denoiser.pt and their summaries to '
                                     '--out, checked against onnxruntime (fails above 1e-4). Then `physguide train '
                                     'encoder --init OUT/encoder.pt` trains on from the shipped encoder, and '
                                     '`physguide train export --models OUT` exports what OUT holds.')
    ti.add_argument('--models', default=None, help='ONNX folder (default: the package\'s shipped models)')
    ti.add_argument('--out', '-o', default='build/models_shipped', help='checkpoint folder (default build/models_shipped)')
    ti.set_defaults(func=cmd_train_import)
