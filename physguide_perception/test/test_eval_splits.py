"""`physguide eval` on both held-out splits (validation subjects and unseen activities), with the
per-activity breakdown, the gait column and the camera kinds (needs the shared motion capture)."""

import json
import subprocess
import sys

import numpy as np
import pytest

from physguide_physics.datadir import default_mocap_dir

MOCAP = default_mocap_dir()
needs_cmu_more = pytest.mark.skipif(MOCAP is None or not (MOCAP / 'cmu_more').is_dir(),
                                    reason='no cmu_more motion capture found (set PHYSGUIDE_DATA)')
#: short clips: CMU 49_04 (run, unseen), 90_09 (cartwheel, unseen), 78_07 and 78_04 (validation)
CLIPS = ['49_04_-_run', 'mocap_animations__90__90_09', 'mocap_animations__78__78_07', 'mocap_animations__78__78_04']


@pytest.fixture(scope='module')
def data(tmp_path_factory):
    from physguide_physics.dataset import build
    out = tmp_path_factory.mktemp('heldout')
    report = build(MOCAP, out, progress=False, only=CLIPS, workers=2)
    assert report['built'] == 4, report['failed']
    assert sorted(c['split'] for c in report['clips']) == ['unseen', 'unseen', 'val', 'val']
    return out


@needs_cmu_more
@pytest.mark.parametrize('split,groups', [('unseen', {'jumps', 'acrobatics'}),
                                          ('val', {'walk and run', 'everyday and gestures'})])
def test_eval_smoke_on_both_held_out_splits(data, tmp_path, split, groups):
    out = tmp_path / 'report.json'
    res = subprocess.run([sys.executable, '-m', 'physguide_bringup.cli', 'eval', '--split', split, '--data', str(data),
                          '--rows', 'encoder sample', 'encoder + tracking', '--cameras', 'handheld',
                          '--json', str(out), '--workers', '2', '--no-progress'],
                         capture_output=True, text=True, timeout=900)
    assert res.returncode == 0, res.stderr
    report = json.loads(out.read_text())
    assert report['split'] == split and report['cameras'] == 'handheld' and len(report['clips']) == 2
    enc, post = report['rows']
    assert enc['frames'] == post['frames'] > 60
    assert post['frames_with_pose'] > 0 and 0 <= post['success'] <= 1
    assert np.isfinite(post['stance_ankle']) and post['stance_ankle'] > 0      # the gait column
    assert set(report['activities']) == groups
    assert set(report['activity_of'].values()) == groups
    for part in report['activities'].values():
        assert part['clips'] == 1 and set(part['rows']) == {enc['row'], post['row']}
        assert 0 < part['rows'][enc['row']]['frames_with_pose'] <= enc['frames_with_pose']
    # the split's row is the frame-weighted mean of its activities
    w = np.array([p['rows'][enc['row']]['frames_with_pose'] for p in report['activities'].values()], float)
    pa = np.array([p['rows'][enc['row']]['pa_mpjpe'] for p in report['activities'].values()])
    assert enc['pa_mpjpe'] == pytest.approx(float(np.average(pa, weights=w)), rel=1e-6)
    assert set(report['camera_kinds']) == {'handheld'} and report['camera_kinds']['handheld']['clips'] == 2
    cams = report['camera_of'].values()
    assert {c['kind'] for c in cams} == {'handheld'} and all(1.2 <= c['camera_height_m'] <= 1.8 for c in cams)
    assert 'stance' in res.stdout and 'activity' in res.stdout


def test_activity_groups():
    from physguide_physics.dataset import activity_group
    assert activity_group('salsa dance') == 'dance'
    assert activity_group('empi') == 'martial arts'
    assert activity_group('cartwheel') == 'acrobatics'
    assert activity_group('get up face down') == 'floor and sitting'
    assert activity_group('walk on uneven terrain') == 'walk and run'
    assert activity_group(None) == 'unlabelled'
    assert activity_group('prairie dog (human subject)') == 'other'


def test_manifest_descriptions_become_activities(tmp_path):
    from physguide_physics.dataset import activities
    (tmp_path / 'cmu').mkdir()
    (tmp_path / 'cmu' / 'MANIFEST.tsv').write_text(
        'staged_path\tcmu_trial\tdescription\n'
        'a/01.bvh.xz\t60_01\tsalsa dance - basic step\n'
        'a/02.bvh.xz\t60_02\t\n')
    got = activities(tmp_path)
    assert got == {str((tmp_path / 'cmu' / 'a' / '01.bvh.xz').resolve()): 'salsa dance'}
    assert activities(tmp_path / 'missing') == {}


@needs_cmu_more
def test_eval_at_60_fps_scores_every_frame_of_the_faster_camera(data, tmp_path):
    reports = {}
    for fps in ('30', '60'):
        out = tmp_path / f'report{fps}.json'
        res = subprocess.run([sys.executable, '-m', 'physguide_bringup.cli', 'eval', '--split', 'val', '--data',
                              str(data), '--rows', 'encoder + tracking', 'ground truth + tracking', '--fps', fps,
                              '--json', str(out),
                              '--workers', '2', '--no-progress'], capture_output=True, text=True, timeout=900)
        assert res.returncode == 0, res.stderr
        assert f'input at {fps} fps' in res.stdout
        reports[fps] = json.loads(out.read_text())
    r30, r60 = reports['30']['rows'][0], reports['60']['rows'][0]
    assert reports['60']['fps'] == 60.0
    assert abs(r60['frames'] - 2 * r30['frames']) <= 4              # twice the frames, each scored
    assert r60['frames_with_pose'] > 0.9 * 2 * r30['frames_with_pose']
    assert r60['pa_mpjpe'] < 1.2 * r30['pa_mpjpe'] and r60['success'] > r30['success'] - 0.1
    # the tracker following the truth itself: the same frames, far closer than any estimate
    for fps, report in reports.items():
        est, truth = report['rows']
        assert truth['row'].startswith('ground truth + tracking') and truth['physics']
        assert truth['frames'] == est['frames'] and truth['frames_with_pose'] >= est['frames_with_pose']
        assert truth['pa_mpjpe'] < 0.5 * est['pa_mpjpe'] and truth['success'] > 0.8, (fps, truth)
        assert np.isfinite(truth['stance_ankle']) and truth['penetration'] < 5
