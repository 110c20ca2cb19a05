"""What a fresh machine needs: the runtime works without the training extras (torch, onnx), OpenCV
is the headless build, and every compiled module of the venv links only against the system
libraries the README lists (no X11, GL or glib)."""

import importlib.metadata
import os
import subprocess
import sys
import textwrap

import pytest

#: the system libraries the venv's compiled modules may link against (README, "Two commands":
#: Debian/Ubuntu packages libc6, libgcc-s1, libstdc++6 and zlib1g)
SYSTEM_LIBS = {'libc.so.6', 'libdl.so.2', 'libgcc_s.so.1', 'libm.so.6', 'libpthread.so.0', 'librt.so.1',
               'libstdc++.so.6', 'libutil.so.1', 'libz.so.1', 'ld-linux-x86-64.so.2'}


def _compiled_modules():
    site = next(p for p in sys.path if p.endswith('site-packages') and p.startswith(sys.prefix))
    for root, _, names in os.walk(site):
        for n in names:
            path = os.path.join(root, n)
            if ('.so' in n) and not os.path.islink(path):
                yield path


def test_compiled_modules_need_only_the_documented_system_libraries():
    files = list(_compiled_modules())
    assert len(files) > 100
    bundled = {os.path.basename(f) for f in files}
    system, missing = {}, {}
    for i in range(0, len(files), 40):
        out = subprocess.run(['ldd', *files[i:i + 40]], capture_output=True, text=True).stdout
        current = None
        for line in out.splitlines():
            if not line.startswith('\t'):
                current = line.rstrip(':')
                continue
            parts = line.split()
            if 'not found' in line:
                if parts[0] not in bundled:       # loaded by its wheel's main library otherwise
                    missing.setdefault(parts[0], current)
            elif '=>' in line and len(parts) >= 3 and parts[2].startswith('/') and not parts[2].startswith(sys.prefix):
                system.setdefault(os.path.basename(parts[2]), current)
    assert not missing, f'libraries found nowhere: {missing}'
    extra = {lib: user for lib, user in system.items() if lib not in SYSTEM_LIBS}
    assert not extra, f'system libraries the README does not list: {extra}'


def test_opencv_is_headless_and_the_desktop_extras_are_absent():
    import cv2
    assert 'headless' in importlib.metadata.distribution('opencv-contrib-python-headless').metadata['Name']
    for dist in ('opencv-contrib-python', 'opencv-python', 'jax', 'jaxlib'):
        with pytest.raises(importlib.metadata.PackageNotFoundError):
            importlib.metadata.distribution(dist)
    assert cv2.imencode('.png', __import__('numpy').zeros((4, 4, 3), 'uint8'))[0]


def test_the_runtime_works_without_the_training_extras():
    code = textwrap.dedent('''
        import importlib.abc, sys
        class Block(importlib.abc.MetaPathFinder):
            def find_spec(self, name, path=None, target=None):
                if name.split('.')[0] in ('torch', 'onnx', 'jax', 'jaxlib'):
                    raise ImportError('blocked: ' + name)
        sys.meta_path.insert(0, Block())
        import numpy as np
        from skimage import data
        from physguide_perception.detector import make_detector
        detector = make_detector('mediapipe_pose', static_image_mode=True)
        assert detector.detect(data.astronaut()) is not None
        from physguide_perception.runtime import MotionModels
        from physguide_perception.sampling import EstimatorConfig
        import physguide_perception.nodes.motion_estimator, physguide_perception.nodes.keypoint_detector
        import physguide_physics.nodes.tracker_node, physguide_bringup.demo, physguide_bringup.cli
        MotionModels()
        print('runtime ok')
    ''')
    res = subprocess.run([sys.executable, '-c', code], capture_output=True, text=True, timeout=120)
    assert res.returncode == 0 and 'runtime ok' in res.stdout, res.stderr[-3000:]
