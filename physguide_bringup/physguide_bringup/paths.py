"""Where physguide's shipped files and the user's data are (ROS-free).

Config and launch files are looked up in the source tree first (editable
installs, a checkout), then in the package's ament share directory (colcon or
wheel installs), so the same code works in pip mode and in a ROS 2 workspace.
"""

from __future__ import annotations

import os
from pathlib import Path

PACKAGE = 'physguide_bringup'
_SOURCE_ROOT = Path(__file__).resolve().parents[1]   # physguide_bringup/ (the ROS package)


def package_share() -> Path:
    """Directory holding this package's ``config/`` and ``launch/``."""
    if (_SOURCE_ROOT / 'config').is_dir():
        return _SOURCE_ROOT
    try:
        from ament_index_python.packages import get_package_share_directory
        return Path(get_package_share_directory(PACKAGE))
    except Exception:  # noqa: BLE001 - ament index absent or package not registered
        pass
    raise FileNotFoundError(
        f'cannot find the {PACKAGE} share directory (config/, launch/); '
        'install the package (make setup, or colcon build) or run from a checkout')


def config_file(name: str) -> Path:
    """Path of a shipped file in ``config/``, for example ``graph.yaml``."""
    return package_share() / 'config' / name


def repo_root() -> Path | None:
    """The checkout's root when running from one (it holds physguide_msgs/), else None."""
    root = _SOURCE_ROOT.parent
    return root if (root / 'physguide_msgs').is_dir() else None


def default_data_dir() -> Path | None:
    """Default data location: $PHYSGUIDE_DATA, else ``../shared/data`` beside the checkout.

    Returns None when neither exists; callers then ask the user for a path.
    """
    env = os.environ.get('PHYSGUIDE_DATA')
    if env:
        return Path(env)
    root = repo_root()
    if root is not None:
        cand = root.parent / 'shared' / 'data'
        if cand.is_dir():
            return cand
    return None
