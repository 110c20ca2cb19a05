import sys
from pathlib import Path

import pytest

from physguide_physics.datadir import default_mocap_dir

sys.path.insert(0, str(Path(__file__).resolve().parent))     # test helpers (fbx_fixture, ...)


@pytest.fixture(scope='session')
def mocap_dir():
    """The shared motion capture (``$PHYSGUIDE_DATA/mocap`` or ``shared/data/mocap`` beside the checkout)."""
    path = default_mocap_dir()
    if path is None:
        pytest.skip('no motion capture data found (set PHYSGUIDE_DATA to the folder holding mocap/)')
    return path
