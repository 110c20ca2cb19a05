"""Test-run environment: loopback-only DDS and a private ROS_DOMAIN_ID per run.

Set at import time, before any test creates an rclpy context or starts a ROS
process (child processes inherit the environment).
"""

import os
import sys

_ROOT = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, os.path.join(_ROOT, 'test'))

from physguide_bringup import rosenv  # noqa: E402

os.environ[rosenv.DISCOVERY_RANGE] = 'LOCALHOST'
os.environ[rosenv.PROFILE_VAR] = rosenv.fastdds_profile()
os.environ[rosenv.RMW_VAR] = 'rmw_fastrtps_cpp'
os.environ.setdefault(rosenv.DOMAIN_VAR, str(rosenv.private_domain_id()))
os.environ.setdefault('PYTHONUNBUFFERED', '1')


def pytest_report_header(config):
    return f'physguide: {rosenv.describe()}'
