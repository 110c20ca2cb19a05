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
    from physguide_perception.training import (DenoiserTrainConfig, EncoderTrainConfig, train_denoiser,
                                               train_encoder)
    models = tmp_path / 'models'
    enc = train_encoder(data, models, EncoderTrainConfig(epochs=4, window_stride=16), progress=False)
    assert enc['final']['train_total'] < enc['first']['train_total']
    den = train_denoiser(data, models, DenoiserTrainConfig(epochs=4, cache_windows=24, workers=1),
                         progress=False)
    assert den['final']['train_total'] < den['first']['train_total']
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


def test_shipped_models_run_without_torch():
    code = r'''
import sys
sys.modules['torch'] = None          # importing torch now fails
import numpy as np
from physguide_perception.runtime import MotionModels
m = MotionModels()
rng = np.random.default_rng(0)
mu, sigma = m.encode(rng.normal(size=(16, 56)))
x0 = m.denoise(mu, 500, np.zeros((16, 159)))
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


@needs_data
def test_guidance_beats_the_encoder_sample_on_a_held_out_clip(data):
    from physguide_perception.evaluate import Row, evaluate
    from physguide_perception.sampling import EstimatorConfig, SamplerConfig
    rows = [Row('encoder', EstimatorConfig(physics=False, sampler=SamplerConfig(0, 0))),
            Row('guided', EstimatorConfig(physics=True, sampler=SamplerConfig(5, 3)))]
    report = evaluate(data, 'test', rows, seed=0, workers=1, progress=False)
    enc, guided = report['rows']
    assert guided['frames'] == enc['frames'] > 60
    assert guided['penetration'] < enc['penetration']
    assert guided['floating'] < enc['floating']
    assert guided['mpjpe'] <= enc['mpjpe'] + 5.0
