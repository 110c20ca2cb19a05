import os
from pathlib import Path

import pytest


@pytest.fixture(scope='session')
def mocap_dir() -> Path:
    """The shared motion capture (``$PHYSGUIDE_DATA/mocap`` or ``../shared/data/mocap``)."""
    base = Path(os.environ['PHYSGUIDE_DATA']) if os.environ.get('PHYSGUIDE_DATA') else \
        Path(__file__).resolve().parents[2].parent / 'shared' / 'data'
    path = base / 'mocap'
    if not path.is_dir():
        pytest.skip(f'no motion capture data at {path} (set PHYSGUIDE_DATA)')
    return path
