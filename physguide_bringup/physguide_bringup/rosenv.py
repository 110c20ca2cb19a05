"""Networking defaults for every ROS process physguide starts (ROS-free).

physguide keeps DDS traffic on this machine unless told otherwise:

* ``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST`` (Kilted ignores the older
  ``ROS_LOCALHOST_ONLY``),
* ``FASTDDS_DEFAULT_PROFILES_FILE`` pointing at the shipped profile
  ``config/fastdds_localhost.xml`` (shared memory + UDP on 127.0.0.1 only),
* ``RMW_IMPLEMENTATION=rmw_fastrtps_cpp`` (the RMW the pip wheels carry).

Values the user already set are kept, so a deployment that spans machines
sets its own. These must be in the environment before rclpy creates a context
(DDS reads them when the participant is created).
"""

from __future__ import annotations

import os
import random
from typing import MutableMapping

from .paths import config_file

DISCOVERY_RANGE = 'ROS_AUTOMATIC_DISCOVERY_RANGE'
PROFILE_VAR = 'FASTDDS_DEFAULT_PROFILES_FILE'
RMW_VAR = 'RMW_IMPLEMENTATION'
DOMAIN_VAR = 'ROS_DOMAIN_ID'


def fastdds_profile() -> str:
    """Absolute path of the shipped loopback-only Fast DDS profile."""
    return str(config_file('fastdds_localhost.xml'))


def network_defaults() -> dict[str, str]:
    """The variables physguide sets when they are absent."""
    return {
        DISCOVERY_RANGE: 'LOCALHOST',
        PROFILE_VAR: fastdds_profile(),
        RMW_VAR: 'rmw_fastrtps_cpp',
    }


def apply_network_defaults(env: MutableMapping[str, str] | None = None) -> dict[str, str]:
    """Set the loopback-only defaults in ``env`` (default ``os.environ``) where unset.

    Returns the variables that were set by this call.
    """
    env = os.environ if env is None else env
    applied = {}
    for key, value in network_defaults().items():
        if not env.get(key):
            env[key] = value
            applied[key] = value
    return applied


def private_domain_id(seed: int | None = None) -> int:
    """A ROS_DOMAIN_ID for one test run, in 1..100 (ids 101-232 may collide
    with ephemeral ports on Linux, 0 is everyone's default)."""
    rng = random.Random(seed if seed is not None else os.getpid())
    return rng.randint(1, 100)


def describe(env: MutableMapping[str, str] | None = None) -> str:
    """One line stating the networking settings in force, for logs."""
    env = os.environ if env is None else env
    return (f'{DISCOVERY_RANGE}={env.get(DISCOVERY_RANGE, "")} '
            f'{DOMAIN_VAR}={env.get(DOMAIN_VAR, "0")} '
            f'{PROFILE_VAR}={env.get(PROFILE_VAR, "")}')
