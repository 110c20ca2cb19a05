"""Where physguide's shipped files are (ROS-free); the user's data: :mod:`physguide_physics.datadir`.

Config and launch files are looked up in the source tree first (editable
installs, a checkout), then in the package's ament share directory (colcon or
wheel installs), so the same code works in pip mode and in a ROS 2 workspace.
"""

from __future__ import annotations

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

