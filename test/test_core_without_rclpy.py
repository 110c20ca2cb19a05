"""Every ROS-free core module imports and works with rclpy unavailable."""

from helpers import run_python

CORE_MODULES = [
    'physguide_perception.keypoints',
    'physguide_perception.diffusion',
    'physguide_perception.detector',
    'physguide_physics.skeleton',
    'physguide_physics.rotations',
    'physguide_physics.datadir',
    'physguide_physics.mocap.bvh',
    'physguide_physics.mocap.asf_amc',
    'physguide_physics.mocap.rigs',
    'physguide_physics.humanoid',
    'physguide_physics.retarget',
    'physguide_physics.camera',
    'physguide_physics.synth',
    'physguide_physics.body',
    'physguide_physics.mocap.files',
    'physguide_physics.mocap.fbx',
    'physguide_physics.dataset',
    'physguide_physics.robot.mapping',
    'physguide_physics.robot.retarget',
    'physguide_physics.robot.safety',
    'physguide_physics.robot.stream',
    'physguide_physics.robot.bench',
    'physguide_bringup.rosenv',
    'physguide_bringup.paths',
    'physguide_bringup.graph',
    'physguide_bringup.registry',
    'physguide_bringup.bagio',
    'physguide_bringup.sample',
    'physguide_bringup.export',
    'physguide_bringup.videobag',
]

BLOCK_ROS = '''
import sys
class _Block:
    def find_spec(self, name, path=None, target=None):
        if name.split('.')[0] in ('rclpy', 'rcl_interfaces', 'launch', 'launch_ros'):
            raise ImportError(f'{name} blocked: core modules must not need ROS')
sys.meta_path.insert(0, _Block())
'''


def test_core_modules_import_and_run_without_rclpy(tmp_path):
    code = BLOCK_ROS + f'''
import importlib
for m in {CORE_MODULES!r}:
    importlib.import_module(m)
try:
    import rclpy
except ImportError:
    pass
else:
    raise SystemExit('rclpy was importable: the block did not work')
import numpy as np
from physguide_perception.keypoints import check_frame
from physguide_physics.skeleton import forward_positions, NUM_JOINTS
from physguide_bringup.graph import load_graph
from physguide_bringup.paths import config_file
from physguide_bringup.sample import write_sample_bag
from physguide_bringup.bagio import bag_info
assert check_frame('coco17', np.ones(17), np.ones(17), np.ones(17), (10, 10), 1, None).ok
pos = forward_positions(np.tile(np.eye(3), (NUM_JOINTS, 1, 1)), np.zeros((NUM_JOINTS, 3)), np.ones(3))
assert pos.shape == (NUM_JOINTS, 3)
assert load_graph(config_file('replay.yaml')).nodes
assert load_graph(config_file('camera.yaml')).node('keypoint_detector').parameters['static_image_mode'] is False
from physguide_perception.detector import make_detector
assert make_detector(static_image_mode=True).detect(np.full((64, 64, 3), 128, np.uint8)) is None
write_sample_bag({str(tmp_path / "bag")!r}, frames=5)
assert bag_info({str(tmp_path / "bag")!r}).message_count == 6
bad = [m for m in sys.modules if m.split('.')[0] in ('rclpy', 'rcl_interfaces')]
assert not bad, bad
print('core-ok')
'''
    res = run_python(code)
    assert res.returncode == 0, res.stderr
    assert 'core-ok' in res.stdout
