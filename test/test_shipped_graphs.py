"""Every shipped graph YAML (the files the launch files and `physguide` read), started with
`physguide run` in pip mode, and every node's outputs checked: removing a node from a YAML, or a
node that stops answering, fails a test here. The launch_testing tests in
physguide_bringup/test check the same graphs under `ros2 launch` where launch is installed."""

import cv2
import numpy as np
import pytest
from skimage import data as skdata

from helpers import CONFIG, feed_and_count, start_physguide, stop, wait_for_nodes

from physguide_bringup.bagio import bag_info
from physguide_bringup.demo import SAMPLE as SAMPLE_BAG, SAMPLE_BODY
from physguide_physics.datadir import default_data_dir

#: every shipped graph and the test that starts it with `physguide run` and checks its nodes
COVERED = {
    'graph.yaml': 'test_shipped_graphs.py::test_live_graph_answers_every_frame',
    'robot.yaml': 'test_shipped_graphs.py::test_robot_graph_gives_robot_commands',
    'camera.yaml': 'test_shipped_graphs.py::test_camera_graph_answers_every_image',
    'replay.yaml': 'test_run_graph.py::test_replay_graph_accounts_for_every_frame',
    'demo.yaml': 'test_demo.py (physguide demo runs demo.yaml; every output topic checked)',
    'robot_replay.yaml': 'test_robot_retargeter_node.py (physguide run -c robot_replay.yaml)',
    'video.yaml': 'test_video_command.py (physguide video runs video.yaml; every image and frame checked)',
}

KEYPOINT_TOPICS = {'/keypoints': 'keypoints', '/camera_info': 'camera_info',
                   '/ground_truth/camera_pose': 'camera_pose'}
OUTPUTS = {'keypoints/status': 'physguide_msgs/msg/TrackingStatus',
           'keypoints/checked': 'physguide_msgs/msg/Keypoints2D',
           'motion/status': 'physguide_msgs/msg/TrackingStatus',
           'joint_states': 'sensor_msgs/msg/JointState',
           'root_pose': 'geometry_msgs/msg/PoseStamped',
           'contacts': 'physguide_msgs/msg/ContactArray',
           'tracking_status': 'physguide_msgs/msg/TrackingStatus'}


def test_every_shipped_graph_is_covered():
    shipped = sorted(p.name for p in CONFIG.glob('*.yaml'))
    assert shipped == sorted(COVERED), 'a graph YAML without a test that runs it: add it to COVERED'


def _sample_frames() -> int:
    return next(t.count for t in bag_info(SAMPLE_BAG).topics if t.name == '/keypoints')


def _run_live(config, extra=(), outputs=OUTPUTS, nodes=('keypoints_check', 'motion_estimator', 'physics_tracker')):
    body = str(SAMPLE_BODY)
    proc = start_physguide('run', '-c', str(CONFIG / config), '-p', f'motion_estimator.body={body}',
                           '-p', f'physics_tracker.body={body}', *extra)
    n = _sample_frames()
    try:
        wait_for_nodes(*nodes)
        got = feed_and_count(SAMPLE_BAG, KEYPOINT_TOPICS, outputs,
                             done={'keypoints/status': n, 'motion/status': n}, clock_topic='/keypoints',
                             subscribers={'/keypoints': 2, '/camera_info': 1})
    finally:
        code, _, err = stop(proc)
    assert code == 0, err[-3000:]
    assert 'Traceback' not in err
    return n, got, err


def _check_live_outputs(n, got):
    c, u, r = got['counts'], got['unique_stamps'], got['reasons']
    assert c['keypoints/status'] == u['keypoints/status'] == n, got          # keypoints_check: one per frame
    assert c['keypoints/checked'] >= 0.9 * n
    assert c['motion/status'] == u['motion/status'] == n, got                # motion_estimator: one per frame
    ok = r['motion/status'].get('ok', 0)
    assert ok >= 0.8 * n, r['motion/status']
    # physics_tracker: one joint state, root pose, contact set and status per committed frame
    assert c['joint_states'] == u['joint_states'] >= 0.8 * n, got
    assert c['tracking_status'] == c['contacts'] == c['root_pose'] == c['joint_states'], got
    assert r['tracking_status'].get('ok', 0) >= 0.8 * n, r['tracking_status']


def test_live_graph_answers_every_frame():
    n, got, _ = _run_live('graph.yaml')
    _check_live_outputs(n, got)


def test_robot_graph_gives_robot_commands():
    data = default_data_dir()
    if data is None or not (data / 'robots').is_dir():
        pytest.skip('no robot models found (set PHYSGUIDE_DATA to the folder holding robots/)')
    outputs = {**OUTPUTS, 'robot/joint_states': 'sensor_msgs/msg/JointState',
               'robot/status': 'physguide_msgs/msg/TrackingStatus'}
    n, got, _ = _run_live('robot.yaml', ('-p', f'robot_retargeter.body={SAMPLE_BODY}'), outputs,
                          ('keypoints_check', 'motion_estimator', 'physics_tracker', 'robot_retargeter'))
    _check_live_outputs(n, got)
    c, u = got['counts'], got['unique_stamps']
    # robot_retargeter: one robot command per joint state of the tracker, at its stamp
    assert c['robot/joint_states'] == u['robot/joint_states'] == c['joint_states'], got
    per_frame = {k: v for k, v in got['reasons']['robot/status'].items() if k != 'input_lost'}   # and gaps
    assert sum(per_frame.values()) == c['joint_states'] and per_frame.get('ok', 0) >= 0.8 * n, got


IMAGES = 12


@pytest.fixture(scope='module')
def image_bag(tmp_path_factory):
    """A short generated video (the astronaut over a grey canvas) as an image bag."""
    from physguide_bringup.videobag import write_video_bag
    work = tmp_path_factory.mktemp('camera')
    astro = cv2.cvtColor(cv2.resize(skdata.astronaut(), (240, 240), interpolation=cv2.INTER_AREA),
                         cv2.COLOR_RGB2BGR)
    writer = cv2.VideoWriter(str(work / 'v.avi'), cv2.VideoWriter_fourcc(*'MJPG'), 10.0, (320, 240))
    for k in range(IMAGES):
        frame = np.full((240, 320, 3), 120, np.uint8)
        frame[:, 4 * k:4 * k + 240] = astro
        writer.write(frame)
    writer.release()
    write_video_bag(work / 'v.avi', work / 'bag', progress=False, fov_deg=60.0)
    return work / 'bag'


def test_camera_graph_answers_every_image(image_bag):
    proc = start_physguide('run', '-c', str(CONFIG / 'camera.yaml'))
    outputs = {'keypoints': 'physguide_msgs/msg/Keypoints2D',
               'keypoints/detector_status': 'physguide_msgs/msg/TrackingStatus',
               'keypoints/status': 'physguide_msgs/msg/TrackingStatus',
               'motion/status': 'physguide_msgs/msg/TrackingStatus'}
    try:
        wait_for_nodes('keypoint_detector', 'keypoints_check', 'motion_estimator', 'physics_tracker')
        got = feed_and_count(image_bag, {'/image': 'image', '/camera_info': 'camera_info'}, outputs,
                             done={'motion/status': IMAGES, 'keypoints/status': IMAGES}, clock_topic='/image',
                             subscribers={'/image': 1, '/camera_info': 2}, rate_hz=4.0, timeout=120)
    finally:
        code, _, err = stop(proc)
    assert code == 0, err[-3000:]
    c, u = got['counts'], got['unique_stamps']
    # keypoint_detector: one keypoints message and one status per image; the rest of the graph follows
    assert c['keypoints'] == u['keypoints'] == IMAGES, got
    assert c['keypoints/detector_status'] == IMAGES, got
    assert got['reasons']['keypoints/detector_status'].get('ok', 0) >= IMAGES - 1, got
    assert c['keypoints/status'] == IMAGES and c['motion/status'] == u['motion/status'] == IMAGES, got
