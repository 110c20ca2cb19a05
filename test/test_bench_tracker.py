"""`physguide bench tracker` runs on a small built data set and reports every documented key."""

import json

import pytest

from helpers import physguide

from physguide_physics.datadir import default_mocap_dir

MOCAP = default_mocap_dir()
pytestmark = pytest.mark.skipif(MOCAP is None, reason='no motion capture data found (set PHYSGUIDE_DATA)')


def test_bench_tracker_smoke(tmp_path):
    out = tmp_path / 'data'
    built = physguide('data', 'build', '--mocap', str(MOCAP), '--out', str(out), '--only', '007_03',
                      '--no-progress', timeout=600)
    assert built.returncode == 0, built.stderr
    res = physguide('bench', 'tracker', '--data', str(out), '--conditions', 'clean', 'height+10',
                    '--json', str(tmp_path / 'b.json'), '--no-progress', timeout=600)
    assert res.returncode == 0, res.stderr
    result = json.loads((tmp_path / 'b.json').read_text())
    assert set(result['conditions']) == {'clean', 'height+10'}
    keys = {'success', 'tracking_error_mm', 'foot_skating_mm', 'penetration_mm', 'max_penetration_mm', 'floating_mm'}
    for row in result['conditions'].values():
        assert set(row['reference']) == keys == set(row['simulated'])
    # the reference floats 10 cm; the simulated character does not
    assert result['conditions']['height+10']['reference']['floating_mm'] > 80
    assert result['conditions']['height+10']['simulated']['floating_mm'] < 10
    assert result['conditions']['clean']['simulated']['success'] >= 0.9
    assert result['speed']['simulated_seconds_per_wall_second'] > 0
    assert 'speed:' in res.stdout
    missing = physguide('bench', 'tracker', '--data', str(tmp_path / 'nothing'))
    assert missing.returncode == 1 and 'error' in missing.stderr
