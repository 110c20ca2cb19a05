"""Training smoke runs, ONNX export and parity, the shipped models, and physics guidance on a
held-out clip (needs the shared motion capture; skips without it)."""

import json
import subprocess
import sys

import numpy as np
import pytest

from physguide_physics.datadir import default_mocap_dir

MOCAP = default_mocap_dir()
needs_data = pytest.mark.skipif(MOCAP is None, reason='no motion capture data found (set PHYSGUIDE_DATA)')
TRAIN_CLIPS = ['TMoCo_InverseKinematics__bvh__02_01', 'cmu_iclone__All_BVH__subjects__006__006_01']
TEST_CLIP = 'cmu_iclone__All_BVH__subjects__007__007_03'


@pytest.fixture(scope='module')
def data(tmp_path_factory):
    if MOCAP is None:
        pytest.skip('no motion capture data found (set PHYSGUIDE_DATA)')
    from physguide_physics.dataset import build
    out = tmp_path_factory.mktemp('data')
    report = build(MOCAP, out, progress=False, only=TRAIN_CLIPS + [TEST_CLIP])
    assert {c['split'] for c in report['clips']} >= {'train', 'test'}
    return out


@needs_data
def test_smoke_training_lowers_the_losses_and_exports_with_parity(data, tmp_path):
    from physguide_perception.export import export, parity
    from physguide_perception.models import DenoiserConfig
    from physguide_perception.runtime import MotionModels
    from physguide_perception.training import (DenoiserTrainConfig, EncoderTrainConfig, train_denoiser,
                                               train_encoder)
    models = tmp_path / 'models'
    enc = train_encoder(data, models, EncoderTrainConfig(epochs=4, window_stride=16), progress=False)
    # observations are re-drawn every epoch, so the training loss is noisy; the validation set is
    # fixed. Its pelvis-aligned joint error is what four epochs on two clips must lower, below the
    # untrained network's (233 mm here, 218 after the four epochs; most of the fall comes in the
    # first epoch): the root's depth (one camera) is not learned yet, and its term wanders either way
    assert enc['final']['val_mpjpe_mm'] < 0.97 * enc['initial']['val_mpjpe_mm']
    assert enc['final']['val_mpjpe_mm'] <= enc['first']['val_mpjpe_mm']
    # a denoiser of another shape than the shipped one (train denoiser --width --dilations): its
    # architecture goes into the checkpoint, model.json and the ONNX graph
    arch = DenoiserConfig(width=96, dilations=(1, 2, 1))
    den = train_denoiser(data, models, DenoiserTrainConfig(epochs=4, cache_windows=24, workers=1), arch,
                         progress=False)
    # the denoiser's validation set gains the guided windows once the cache is rolled out, so its
    # total is not comparable across that epoch; the joint error on it is what must fall
    assert den['final']['val_mpjpe_mm'] < den['first']['val_mpjpe_mm']
    for name in ('encoder', 'denoiser'):
        assert (models / f'{name}.pt').is_file() and (models / f'{name}_loss.png').stat().st_size > 0
        rows = (models / f'{name}_log.csv').read_text().splitlines()
        assert len(rows) == 5                                    # header + one line per epoch
        saved = json.loads((models / f'{name}.json').read_text())
        assert saved['train']['seed'] in (0, 1) and 'model' in saved
    meta = export(models, tmp_path / 'onnx')
    assert set(meta['files']) == {'encoder.onnx', 'denoiser.onnx'}
    diff = parity(models, tmp_path / 'onnx')
    assert max(diff.values()) <= 1e-4, diff
    assert meta['denoiser']['width'] == 96 and list(meta['denoiser']['dilations']) == [1, 2, 1]
    from physguide_perception.guidance import CONDITION_DIM
    run = MotionModels(tmp_path / 'onnx')
    mu, _ = run.encode(np.random.default_rng(0).normal(size=(16, 56)))
    x0 = run.denoise(mu, 500, np.zeros((16, CONDITION_DIM)))
    assert x0.shape == mu.shape and np.isfinite(x0).all()


def test_the_denoisers_rollouts_are_tracked_as_the_shipped_one_was():
    """The tracker of the denoiser's training rollouts is the node's but for the ankle strategy,
    off as it was when the shipped denoiser was trained (the tracker's default has it on)."""
    pytest.importorskip('torch')
    from dataclasses import replace
    from physguide_perception.training import DenoiserTrainConfig
    from physguide_physics.tracker import TrackerConfig
    rollouts = DenoiserTrainConfig().tracker
    assert rollouts.stance_foot == 0.0 and TrackerConfig().stance_foot == 1.0
    assert replace(rollouts, stance_foot=1.0) == TrackerConfig()


@needs_data
def test_mirrored_training_windows_are_the_reflected_clips(data):
    """WindowData with mirror: each training clip and its twin, whose COCO sites and joints are the
    clip's reflected about the world's xz plane (left and right traded) and whose contact labels
    are traded; a window drawn from the twin is one more window of the same body."""
    from physguide_perception.keypoints import COCO17
    from physguide_perception.training import WindowData
    from physguide_physics.skeleton import JOINTS, twin_name
    plain = WindowData(data, ('train',), 16, 16)
    both = WindowData(data, ('train',), 16, 16, mirror=True)
    assert len(both.clips) == 2 * len(plain.clips) and len(both.windows) == 2 * len(plain.windows)
    reflect = np.array([1.0, -1.0, 1.0])
    coco_twin = [COCO17.index(twin_name(k)) for k in COCO17]
    joint_twin = [JOINTS.index(twin_name(j)) for j in JOINTS]
    for clip, twin in zip(both.clips[0::2], both.clips[1::2]):
        assert twin['id'] == clip['id'] + ':mirror' and twin['body'] == clip['body']
        np.testing.assert_allclose(twin['coco'], clip['coco'][:, coco_twin] * reflect, atol=1e-6)
        np.testing.assert_allclose(twin['joints'], clip['joints'][:, joint_twin] * reflect, atol=1e-6)
        np.testing.assert_array_equal(twin['contacts'], clip['contacts'][:, ::-1])
    # the feet's labels differ somewhere, so that the trade is tested
    assert any(not np.array_equal(c['contacts'][:, 0], c['contacts'][:, 1]) for c in plain.clips)


def test_shipped_models_import_back_to_torch_and_export_the_same(tmp_path):
    pytest.importorskip('torch')
    from physguide_perception.export import export, import_models
    from physguide_perception.runtime import DEFAULT_MODELS, MotionModels
    diff = import_models(DEFAULT_MODELS, tmp_path / 'models')
    assert set(diff) == {'encoder_mean', 'encoder_log_std', 'denoiser_x0'} and max(diff.values()) <= 1e-4, diff
    shipped = json.loads((DEFAULT_MODELS / 'model.json').read_text())
    meta = export(tmp_path / 'models', tmp_path / 'onnx')
    # everything but the files' hashes comes back: architectures, normalization, training summary
    assert {k: v for k, v in meta.items() if k != 'files'} == {k: v for k, v in shipped.items() if k != 'files'}
    rng = np.random.default_rng(3)
    feats, lms = rng.normal(size=(20, 56)), rng.normal(size=(20, 69))
    a, b = MotionModels(DEFAULT_MODELS), MotionModels(tmp_path / 'onnx')
    for x, y in zip(a.encode_raw(feats[None].astype(np.float32), lms[None].astype(np.float32)),
                    b.encode_raw(feats[None].astype(np.float32), lms[None].astype(np.float32))):
        assert np.abs(x - y).max() < 1e-4


def test_shipped_models_run_without_torch():
    code = r'''
import sys
sys.modules['torch'] = None          # importing torch now fails
import numpy as np
from physguide_perception.runtime import MotionModels
m = MotionModels()
rng = np.random.default_rng(0)
mu, sigma = m.encode(rng.normal(size=(16, 56)))
from physguide_perception.guidance import CONDITION_DIM
x0 = m.denoise(mu, 500, np.zeros((16, CONDITION_DIM)))
assert mu.shape == (16, 136) and x0.shape == (16, 136)
assert np.isfinite(mu).all() and np.isfinite(x0).all() and (sigma > 0).all()
print('ok', m.window)
'''
    res = subprocess.run([sys.executable, '-c', code], capture_output=True, text=True, timeout=120)
    assert res.returncode == 0, res.stderr
    assert res.stdout.startswith('ok')


def test_damaged_model_folder_is_a_clear_error(tmp_path):
    import shutil
    from physguide_perception.runtime import DEFAULT_MODELS, ModelError, MotionModels
    with pytest.raises(ModelError, match='not found'):
        MotionModels(tmp_path)
    shutil.copytree(DEFAULT_MODELS, tmp_path / 'm')
    with open(tmp_path / 'm' / 'denoiser.onnx', 'ab') as fh:
        fh.write(b'x')
    with pytest.raises(ModelError, match='hash'):
        MotionModels(tmp_path / 'm')


@pytest.fixture(scope='module')
def guided_vs_encoder(data):
    from dataclasses import replace

    from physguide_perception.evaluate import Row, evaluate
    from physguide_perception.sampling import EstimatorConfig, SamplerConfig
    # guidance against the encoder sample, both without the estimator's smoothing and without
    # putting each frame on the floor (the paper's comparison; both are later stages with tests of
    # their own, and the second would put the encoder's frames onto the floor too)
    raw = EstimatorConfig(smooth=0.0, smooth_root=0.0, ground_band=0.0)
    rows = [Row('encoder', replace(raw, physics=False, sampler=SamplerConfig(0, 0))),
            Row('guided', replace(raw, physics=True, sampler=SamplerConfig(5, 1)))]
    report = evaluate(data, 'test', rows, seed=0, workers=1, progress=False)
    enc, guided = report['rows']
    assert guided['frames'] == enc['frames'] > 60
    return enc, guided


@needs_data
def test_guidance_lowers_penetration_without_losing_accuracy(guided_vs_encoder):
    enc, guided = guided_vs_encoder
    assert guided['penetration'] < enc['penetration']
    assert guided['mpjpe'] <= enc['mpjpe'] + 5.0


@needs_data
def test_guidance_lowers_floating(guided_vs_encoder):
    enc, guided = guided_vs_encoder
    assert guided['floating'] < enc['floating']


def _walking_keypoints(n, rng):
    """A person's worth of plausible COCO-17 detections (a standing figure swaying), pixels."""
    base = np.array([[320, 100], [325, 95], [315, 95], [330, 98], [310, 98], [345, 140], [295, 140],
                     [355, 190], [285, 190], [360, 235], [280, 235], [335, 240], [305, 240],
                     [338, 310], [302, 310], [340, 380], [300, 380]], float)
    out = np.empty((n, 17, 3))
    for f in range(n):
        out[f, :, :2] = base + [8 * np.sin(f / 10), 0] + rng.normal(0, 1.5, (17, 2))
        out[f, :, 2] = 0.9
    return out


# at 2/2 one frame of the short gap fails tracking on this seed; at 4/4 all three are tracked
@pytest.mark.parametrize('stride,lookahead,min_frames,gap_tracked', [(2, 2, 8, False), (4, 4, 16, True)])
def test_streaming_estimator_gives_every_frame_exactly_once(stride, lookahead, min_frames, gap_tracked):
    from physguide_physics.humanoid import BodyDims, build_humanoid
    from physguide_physics.tracker import Tracker
    from physguide_perception.motion import camera_from_info, camera_pose_from_parameters
    from physguide_perception.runtime import MotionModels
    from physguide_perception.sampling import EstimatorConfig, LocalTracker, SamplerConfig, SlidingWindowEstimator
    rng = np.random.default_rng(0)
    hum = build_humanoid(BodyDims.standard(1.75))
    rot, pos = camera_pose_from_parameters(1.2, 5.0)
    cam = camera_from_info({'k': [500, 0, 320, 0, 500, 240, 0, 0, 1], 'width': 640, 'height': 480}, rot, pos)
    kp = _walking_keypoints(70, rng)
    kp[20:23] = np.nan                     # a short gap: filled in
    kp[40:58] = np.nan                     # longer than max_gap: the person is gone, then back
    est = SlidingWindowEstimator(MotionModels(), hum, cam,
                                 EstimatorConfig(stride=stride, lookahead=lookahead, min_frames=min_frames,
                                                 max_gap=15, sampler=SamplerConfig(5, 2)),
                                 LocalTracker(Tracker(hum)), seed=0)
    out = []
    for f in range(70):
        out += est.push(f, kp[f])
    out += est.flush()
    assert [fr.stamp for fr in out] == list(range(70))
    status = {fr.stamp: fr.status for fr in out}
    # the short gap is filled in from its neighbours (with a pose; tracked or not)
    assert all(status[f] in ('interpolated', 'tracking_failed') for f in (20, 21, 22))
    assert any(status[f] == 'interpolated' for f in (20, 21, 22))
    if gap_tracked:
        assert all(status[f] == 'interpolated' for f in (20, 21, 22))
    assert all(status[f] == 'no_person' for f in range(55, 58))
    assert not any(status[f] == 'ok' for f in range(40, 58))
    assert status[60] == 'ok'
    for fr in out:
        if fr.qpos is not None:
            assert np.isfinite(fr.qpos).all() and np.isfinite(fr.kinematic).all()
        else:
            assert fr.status == 'no_person'
    with pytest.raises(ValueError):
        EstimatorConfig(window=8, stride=6, lookahead=4).validate()
    with pytest.raises(ValueError):
        EstimatorConfig(window=8, min_frames=9).validate()


@needs_data
def test_eval_command_scores_any_mocap_folder(tmp_path):
    import shutil
    from physguide_physics.dataset import discover
    src = next(s for s in discover(MOCAP)[0] if TEST_CLIP.split('__')[-1] in s.clip_id)
    folder = tmp_path / 'my mocap'
    folder.mkdir()
    shutil.copy(src.path, folder / src.path.name)
    res = subprocess.run([sys.executable, '-m', 'physguide_bringup.cli', 'eval', '--mocap', str(folder),
                          '--work', str(tmp_path / 'work'), '--rows', 'encoder sample', 'encoder + tracking',
                          '--json', str(tmp_path / 'r.json'), '--workers', '1', '--no-progress'],
                         capture_output=True, text=True, timeout=600)
    assert res.returncode == 0, res.stderr
    report = json.loads((tmp_path / 'r.json').read_text())
    assert [r['row'] for r in report['rows']] == ['encoder sample', 'encoder + tracking (post-processing)']
    assert report['rows'][0]['frames'] > 60 and len(report['clips']) == 1
    assert np.isnan(report['rows'][0]['success']) and 0 <= report['rows'][1]['success'] <= 1
    # one clip: its own figures are the table's
    (clip, rows), = report['per_clip'].items()
    assert clip == report['clips'][0]
    for row in report['rows']:
        assert rows[row['row']]['pa_mpjpe'] == pytest.approx(row['pa_mpjpe'])
        assert rows[row['row']]['frames'] == row['frames']
    assert 'PA-MPJPE' in res.stdout


def test_eval_command_without_data_is_a_clear_error(tmp_path):
    res = subprocess.run([sys.executable, '-m', 'physguide_bringup.cli', 'eval', '--data', str(tmp_path)],
                         capture_output=True, text=True, timeout=120)
    assert res.returncode == 1
    assert 'physguide data build' in res.stderr and 'Traceback' not in res.stderr


def test_consecutive_estimates_join_when_smoothed_across_committed_frames():
    from physguide_physics.humanoid import BodyDims, build_humanoid
    from physguide_perception.motion import camera_from_info, camera_pose_from_parameters
    from physguide_perception.runtime import MotionModels
    from physguide_perception.sampling import EstimatorConfig, SamplerConfig, SlidingWindowEstimator
    hum = build_humanoid(BodyDims.standard(1.75))
    rot, pos = camera_pose_from_parameters(1.2, 5.0)
    cam = camera_from_info({'k': [500, 0, 320, 0, 500, 240, 0, 0, 1], 'width': 640, 'height': 480}, rot, pos)
    kp = _walking_keypoints(60, np.random.default_rng(3))
    models = MotionModels()

    def root_jerk(history):
        cfg = EstimatorConfig(physics=False, smooth=2.0, smooth_root=8.0, history=history,
                              sampler=SamplerConfig(5, 0))
        est = SlidingWindowEstimator(models, hum, cam, cfg, seed=0)
        out = []
        for f in range(60):
            out += est.push(f, kp[f])
        out += est.flush()
        root = np.array([fr.kinematic[:3] for fr in out])
        return np.linalg.norm(np.diff(root, 2, axis=0), axis=1).mean()
    # each estimate is smoothed on its own, it jumps where the next one takes over
    assert root_jerk(True) < 0.7 * root_jerk(False)


@pytest.mark.parametrize('min_keypoints,status', [(8, 'interpolated'), (4, 'ok')])
def test_a_detection_with_too_few_keypoints_is_filled_in(min_keypoints, status):
    from physguide_physics.humanoid import BodyDims, build_humanoid
    from physguide_perception.motion import camera_from_info, camera_pose_from_parameters
    from physguide_perception.runtime import MotionModels
    from physguide_perception.sampling import EstimatorConfig, SamplerConfig, SlidingWindowEstimator
    hum = build_humanoid(BodyDims.standard(1.75))
    rot, pos = camera_pose_from_parameters(1.2, 5.0)
    cam = camera_from_info({'k': [500, 0, 320, 0, 500, 240, 0, 0, 1], 'width': 640, 'height': 480}, rot, pos)
    kp = _walking_keypoints(40, np.random.default_rng(4))
    kp[20:23, 5:] = np.nan                 # 5 of 17 keypoints left: the person mostly out of view
    est = SlidingWindowEstimator(MotionModels(), hum, cam,
                                 EstimatorConfig(physics=False, min_keypoints=min_keypoints, sampler=SamplerConfig(5, 0)),
                                 seed=0)
    out = []
    for f in range(40):
        out += est.push(f, kp[f])
    out += est.flush()
    assert [fr.stamp for fr in out] == list(range(40))
    assert [fr.status for fr in out[20:23]] == [status] * 3
    assert all(fr.status == 'ok' for fr in out[:20] + out[23:])
    with pytest.raises(ValueError):
        EstimatorConfig(min_keypoints=0).validate()


def test_the_foot_losses_count_only_the_truths_stance_feet():
    """foot_losses: zero for a prediction equal to the truth; a stance foot held 5 cm up along the
    world's up (not the camera's axes) costs w_foot_height x (5 cm)^2 and reads 50 mm, with no
    velocity cost; the same foot sliding 1 cm a frame costs w_foot_vel x (1 cm)^2; whatever the
    swinging foot does costs nothing."""
    import torch
    from types import SimpleNamespace

    from physguide_physics.skeleton import JOINTS
    from physguide_perception.training import foot_losses
    cfg = SimpleNamespace(w_foot_height=2500.0, w_foot_vel=2500.0)
    gen = torch.Generator().manual_seed(0)
    gt = torch.randn(2, 8, 24, 3, generator=gen)
    contacts = torch.zeros(2, 8, 2)
    contacts[0, :4, 0] = 1.0                                 # the left foot stands in frames 0..3 of window 0
    up = torch.tensor([[0.0, -0.6, -0.8], [0.0, -1.0, 0.0]])   # a camera looking down; y down
    left = [JOINTS.index('left_ankle'), JOINTS.index('left_foot')]
    right = [JOINTS.index('right_ankle'), JOINTS.index('right_foot')]
    same = foot_losses(gt.clone(), gt, contacts, up, cfg)
    assert all(float(v) == 0.0 for v in same.values())
    lifted = gt.clone()
    lifted[0, :, left] += 0.05 * up[0]
    lifted[0, :, right] += torch.randn(8, 2, 3, generator=gen)      # the swinging foot: not counted
    out = foot_losses(lifted, gt, contacts, up, cfg)
    assert float(out['stance_mm']) == pytest.approx(50.0, rel=1e-4)
    assert float(out['foot_height']) == pytest.approx(2500.0 * 0.05 ** 2, rel=1e-4)
    assert float(out['foot_vel']) == pytest.approx(0.0, abs=1e-9)
    sliding = gt.clone()
    sliding[0, :, left, 0] += 0.01 * torch.arange(8.0)[:, None]
    out = foot_losses(sliding, gt, contacts, up, cfg)
    assert float(out['foot_vel']) == pytest.approx(2500.0 * 0.01 ** 2, rel=1e-4)
    assert float(out['foot_height']) == pytest.approx(0.0, abs=1e-9)


def test_a_model_folder_is_read_or_refused_with_the_reason(tmp_path):
    """model.json read without opening the networks (the window eval and the node compare against);
    a missing, damaged or foreign model.json is a ModelError that says which, and MotionModels says the same."""
    from physguide_perception.runtime import DEFAULT_MODELS, ModelError, MotionModels, read_model_meta, trained_window
    assert trained_window(DEFAULT_MODELS) == read_model_meta(DEFAULT_MODELS)['window'] == MotionModels().window
    assert trained_window(tmp_path) is None
    with pytest.raises(ModelError, match='not found: export models'):
        MotionModels(tmp_path)
    (tmp_path / 'model.json').write_text('{"format": ')
    with pytest.raises(ModelError, match='not valid JSON'):
        read_model_meta(tmp_path)
    for text in ('[1, 2]', '{"format": "other", "window": 16}'):
        (tmp_path / 'model.json').write_text(text)
        with pytest.raises(ModelError, match='format .* expected'):
            MotionModels(tmp_path)
        assert trained_window(tmp_path) is None


def test_a_batch_of_windows_is_denoised_as_each_alone():
    """The mirror pair goes through the shipped denoiser as one batch of two: the same answers, bit for bit."""
    from physguide_perception.guidance import CONDITION_DIM
    from physguide_perception.runtime import MotionModels
    models, rng = MotionModels(), np.random.default_rng(5)
    x, cond = rng.normal(size=(2, 16, models.mean.size)), rng.normal(size=(2, 16, CONDITION_DIM))
    both = models.denoise_batch(x, 300, cond)
    assert both.shape == x.shape and both.dtype == np.float64
    for k in range(2):
        np.testing.assert_array_equal(both[k], models.denoise(x[k], 300, cond[k]))
    assert not np.array_equal(both[0], both[1])
    with pytest.raises(ValueError, match='values per frame'):
        models.denoise_batch(x, 300, cond[..., :-1])
