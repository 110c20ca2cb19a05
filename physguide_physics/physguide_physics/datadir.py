"""Where the user's data is by default (ROS-free).

``$PHYSGUIDE_DATA`` when set; otherwise the first ``shared/data`` folder found beside the
checkout or beside one of its parent folders (``../shared/data`` in the usual layout).
Data is never looked for inside the repository and never copied into it.
"""

from __future__ import annotations

import os
from pathlib import Path

_CHECKOUT = Path(__file__).resolve().parents[2]      # the repository root in a checkout


def default_data_dir() -> Path | None:
    """The default data folder, or None when there is none (callers then ask for a path)."""
    env = os.environ.get('PHYSGUIDE_DATA')
    if env:
        return Path(env)
    for parent in _CHECKOUT.parents:
        cand = parent / 'shared' / 'data'
        if cand.is_dir():
            return cand
    return None


def default_mocap_dir() -> Path | None:
    """``<default data>/mocap`` when it exists."""
    base = default_data_dir()
    return base / 'mocap' if base is not None and (base / 'mocap').is_dir() else None
