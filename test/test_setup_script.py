"""tools/setup.sh (make setup): idempotent, and a refused package names the step and the package."""

import os
import subprocess
import time

from helpers import ROOT


def test_second_run_skips_every_step():
    t0 = time.monotonic()
    res = subprocess.run(['bash', str(ROOT / 'tools' / 'setup.sh')], capture_output=True, text=True,
                         timeout=600)
    elapsed = time.monotonic() - t0
    assert res.returncode == 0, res.stderr
    # the suite runs after `make setup`, so nothing is left to do
    for step in ('dependencies up to date', 'physguide_msgs up to date', 'physguide_bringup up to date'):
        assert step in res.stdout
    assert 'installing' not in res.stdout and 'building' not in res.stdout
    print(f'warm set-up took {elapsed:.2f} s')


def test_refused_package_is_named(tmp_path):
    req = tmp_path / 'req.txt'
    req.write_text('physguide-no-such-package-anywhere==0.0.1\n')
    env = dict(os.environ, VENV=str(tmp_path / 'venv'), PHYSGUIDE_REQUIREMENTS=str(req),
               PHYSGUIDE_SETUP_LOGS=str(tmp_path / 'logs'))
    env.pop('VIRTUAL_ENV', None)
    res = subprocess.run(['bash', str(ROOT / 'tools' / 'setup.sh')], capture_output=True, text=True,
                         timeout=300, env=env)
    assert res.returncode == 1
    assert 'FAILED at step "pip install"' in res.stderr
    assert 'the package registry refused: physguide-no-such-package-anywhere==0.0.1' in res.stderr
