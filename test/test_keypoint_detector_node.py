"""keypoint_detector over real DDS: images from another process, one keypoints and one status per image."""

import json
import subprocess
import sys

import numpy as np

from helpers import start_physguide, stop

# Publishes, 0.1 s apart (sensor-data QoS, as a camera driver does), images with stamps 10, 11, ...:
# the astronaut as rgb8, as bgr8 and as mono8, a flat grey image, a yuv422 image, an rgb8
# image whose data is too short, and then, after a camera_info of twice the size, the astronaut again.
# Prints the keypoints and statuses it received, as JSON.
CLIENT = r'''
import json, sys, time
import numpy as np, rclpy
from rclpy.qos import qos_profile_sensor_data, QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import CameraInfo, Image
from skimage import data
from physguide_msgs.msg import Keypoints2D, Keypoints3D, TrackingStatus

rclpy.init()
node = rclpy.create_node('detector_test_client')
pub = node.create_publisher(Image, 'image', qos_profile_sensor_data)
info_pub = node.create_publisher(CameraInfo, 'camera_info', qos_profile_sensor_data)
kps, statuses, worlds = [], [], []
reliable = QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE)
node.create_subscription(Keypoints2D, 'keypoints', kps.append, reliable)
node.create_subscription(TrackingStatus, 'keypoints/detector_status', statuses.append, reliable)
node.create_subscription(Keypoints3D, 'keypoints/world', worlds.append, reliable)

def spin_until(pred, timeout):
    deadline = time.monotonic() + timeout
    while not pred() and time.monotonic() < deadline:
        rclpy.spin_once(node, timeout_sec=0.05)
    return pred()

assert spin_until(lambda: pub.get_subscription_count() > 0 and node.count_publishers('keypoints') > 0, 60)
spin_until(lambda: False, 0.5)                 # let the reverse direction match too

astro = data.astronaut()
def image(sec, pixels, encoding, step=None, data_bytes=None):
    m = Image()
    m.header.stamp.sec, m.header.frame_id = sec, 'camera_optical'
    m.height, m.width = pixels.shape[:2]
    m.encoding = encoding
    m.step = step if step is not None else int(pixels.strides[0])
    m.data = data_bytes if data_bytes is not None else np.ascontiguousarray(pixels).tobytes()
    return m

gray = (0.299 * astro[..., 0] + 0.587 * astro[..., 1] + 0.114 * astro[..., 2]).astype(np.uint8)
frames = [image(10, astro, 'rgb8'), image(11, np.ascontiguousarray(astro[..., ::-1]), 'bgr8'),
          image(12, gray, 'mono8'), image(13, np.full((480, 640, 3), 128, np.uint8), 'rgb8'),
          image(14, np.zeros((480, 640, 2), np.uint8), 'yuv422'),
          image(15, astro, 'rgb8', data_bytes=astro.tobytes()[:1000])]
for m in frames:
    pub.publish(m)
    spin_until(lambda: False, 0.1)
assert spin_until(lambda: len(kps) >= len(frames) and len(statuses) >= len(frames), 60)
info = CameraInfo()
info.width, info.height = 1024, 1024
for _ in range(3):
    info_pub.publish(info)
    spin_until(lambda: False, 0.1)
pub.publish(image(16, astro, 'rgb8'))
spin_until(lambda: len(kps) >= 7 and len(statuses) >= 7 and len(worlds) >= 7, 60)
spin_until(lambda: False, 0.5)                 # nothing more may arrive
print(json.dumps({
    'kps': [dict(sec=m.header.stamp.sec, frame=m.header.frame_id, layout=m.layout, pid=m.person_id,
                 x=list(m.x), y=list(m.y), c=list(m.confidence), w=m.image_width, h=m.image_height) for m in kps],
    'status': [dict(sec=m.header.stamp.sec, ok=m.success, reason=m.reason, msg=m.message) for m in statuses],
    'world': [dict(sec=m.header.stamp.sec, layout=m.layout, pid=m.person_id, x=list(m.x), y=list(m.y), z=list(m.z),
                   c=list(m.confidence), source=m.source) for m in worlds]}))
node.destroy_node()
rclpy.shutdown()
'''

GRAPH = '''
graph:
  name: detector_test
  nodes:
    - name: keypoint_detector
      executable: keypoint_detector
keypoint_detector:
  ros__parameters:
    static_image_mode: true
    image_qos_depth: 20
'''


def test_every_image_gets_one_keypoints_and_one_status(tmp_path):
    graph = tmp_path / 'graph.yaml'
    graph.write_text(GRAPH)
    proc = start_physguide('run', '-c', str(graph))
    try:
        client = subprocess.run([sys.executable, '-c', CLIENT], capture_output=True, text=True, timeout=150)
    finally:
        code, _out, err = stop(proc)
    assert client.returncode == 0, client.stderr[-3000:]
    assert code == 0, err[-3000:]
    got = json.loads(client.stdout.strip().splitlines()[-1])
    kps = {m['sec']: m for m in got['kps']}
    status = {m['sec']: m for m in got['status']}
    assert [m['sec'] for m in got['kps']] == list(range(10, 17))          # one each, in order, image stamps
    assert [m['sec'] for m in got['status']] == list(range(10, 17))
    assert {m['layout'] for m in got['kps']} == {'coco17'}
    assert {m['frame'] for m in got['kps']} == {'camera_optical'}
    assert {s: m['reason'] for s, m in status.items()} == {
        10: 'ok', 11: 'ok', 12: 'ok', 13: 'no_person', 14: 'bad_encoding', 15: 'bad_image', 16: 'ok'}
    assert [s for s, m in status.items() if m['ok']] == [10, 11, 12, 16]
    assert 'yuv422' in status[14]['msg']

    for sec in (10, 11, 12):                       # the person, her nose on her face, image size
        m = kps[sec]
        assert m['pid'] == 0 and len(m['x']) == len(m['y']) == len(m['c']) == 17
        assert (m['w'], m['h']) == (512, 512)
        assert 160 < m['x'][0] < 300 and 60 < m['y'][0] < 175 and m['c'][0] > 0.5
    assert kps[11]['x'] == kps[10]['x'] and kps[11]['y'] == kps[10]['y']   # bgr8 is the same picture
    for sec in (13, 14, 15):                       # explicit empty results
        m = kps[sec]
        assert m['pid'] == -1 and m['x'] == m['y'] == m['c'] == []
    assert (kps[14]['w'], kps[14]['h']) == (640, 480)
    # after a 1024x1024 camera_info the keypoints are on its pixel grid (twice the 512 image)
    m = kps[16]
    assert (m['w'], m['h']) == (1024, 1024)
    assert abs(m['x'][0] - 2 * kps[10]['x'][0]) < 1e-2 and abs(m['y'][0] - 2 * kps[10]['y'][0]) < 1e-2
    assert 'bad_encoding' in err and 'yuv422' in err                       # logged
    # the detector's own 3D (MediaPipe world landmarks): one per image, metric and hip-centred
    world = {m['sec']: m for m in got['world']}
    assert [m['sec'] for m in got['world']] == list(range(10, 17))
    for sec in (10, 11, 12, 16):
        m = world[sec]
        assert m['pid'] == 0 and m['layout'] == 'coco17' and 'world landmarks' in m['source']
        xyz = np.array([m['x'], m['y'], m['z']]).T
        assert xyz.shape == (17, 3) and np.isfinite(xyz).all()
        assert np.abs(xyz[11:13].mean(axis=0)).max() < 0.05               # origin between the hips
        assert xyz[0, 1] < xyz[11, 1] - 0.3                               # the nose above the hips (y down), metres
        assert 0.1 < np.linalg.norm(xyz[5] - xyz[6]) < 0.6                # shoulder width in metres
    np.testing.assert_allclose(world[11]['x'], world[10]['x'])             # bgr8: the same picture
    for sec in (13, 14, 15):
        assert world[sec]['pid'] == -1 and world[sec]['x'] == []


def test_a_model_the_wheel_does_not_ship_is_refused_at_start(tmp_path):
    from helpers import physguide
    graph = tmp_path / 'graph.yaml'
    graph.write_text(GRAPH.replace('static_image_mode: true', 'model_complexity: 2'))
    res = physguide('run', '-c', str(graph), timeout=60)
    assert res.returncode == 1
    assert "node 'keypoint_detector' (keypoint_detector) failed to start: model_complexity 2" in res.stderr
    assert 'not in the installed mediapipe package (shipped: 1)' in res.stderr


# 40 images, each with its camera_info, published at 200 Hz to a detector whose image queue
# keeps one: most images never reach it, and each must still get exactly one status.
BURST = r'''
import json, time
import numpy as np, rclpy
from rclpy.qos import qos_profile_sensor_data, QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import CameraInfo, Image
from skimage import data
from physguide_msgs.msg import TrackingStatus

rclpy.init()
node = rclpy.create_node('detector_burst_client')
pub = node.create_publisher(Image, 'image', qos_profile_sensor_data)
info_pub = node.create_publisher(CameraInfo, 'camera_info', QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE))
statuses = []
node.create_subscription(TrackingStatus, 'keypoints/detector_status', statuses.append,
                         QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE))
def spin_until(pred, timeout):
    deadline = time.monotonic() + timeout
    while not pred() and time.monotonic() < deadline:
        rclpy.spin_once(node, timeout_sec=0.02)
    return pred()
assert spin_until(lambda: pub.get_subscription_count() > 0 and info_pub.get_subscription_count() > 0, 60)
spin_until(lambda: False, 1.0)
astro = data.astronaut()
for k in range(40):
    info = CameraInfo()
    info.header.stamp.sec, info.header.stamp.nanosec = 100, k * 1_000_000
    info.width, info.height = 512, 512
    m = Image()
    m.header = info.header
    m.height, m.width, m.encoding, m.step = 512, 512, 'rgb8', 512 * 3
    m.data = astro.tobytes()
    info_pub.publish(info)
    pub.publish(m)
    time.sleep(0.005)
spin_until(lambda: len(statuses) >= 40, 60)
spin_until(lambda: False, 1.0)                  # nothing more may arrive
print(json.dumps([[m.header.stamp.nanosec // 1_000_000, m.reason] for m in statuses]))
node.destroy_node()
rclpy.shutdown()
'''


def test_images_that_never_reach_the_detector_get_a_dropped_status(tmp_path):
    graph = tmp_path / 'graph.yaml'
    graph.write_text(GRAPH.replace('image_qos_depth: 20', 'image_qos_depth: 1\n    drop_after_s: 3.0'))
    proc = start_physguide('run', '-c', str(graph))
    try:
        client = subprocess.run([sys.executable, '-c', BURST], capture_output=True, text=True, timeout=150)
    finally:
        code, _out, err = stop(proc)
    assert client.returncode == 0, client.stderr[-3000:]
    assert code == 0, err[-3000:]
    got = json.loads(client.stdout.strip().splitlines()[-1])
    frames = sorted(k for k, _ in got)
    assert frames == list(range(40))                    # every image: one status, none twice
    reasons = dict(got)
    dropped = [k for k, r in reasons.items() if r == 'dropped']
    assert dropped and len(dropped) < 40, reasons       # the detector fell behind, and did detect some
    assert {r for r in reasons.values()} <= {'ok', 'dropped'}
    assert 'images never reached the detector' in err


def test_the_detector_says_it_is_busy_while_images_are_announced_or_answered(tmp_path):
    """What a draining graph reads (the node's BusyReport file, written from its own thread): idle at
    start; busy with one image pending once its camera_info came; busy with none pending just after
    the image is answered; idle again BUSY_AFTER_IMAGE_S later."""
    import time

    import rclpy
    from rclpy.parameter import Parameter
    from sensor_msgs.msg import CameraInfo, Image
    from skimage import data

    from physguide_perception.nodes.keypoint_detector import BUSY_AFTER_IMAGE_S, KeypointDetectorNode
    from physguide_physics.node_runtime import BusyReport, read_busy

    path = tmp_path / 'detector.busy'

    def reaches(want, timeout):
        end = time.monotonic() + timeout
        while time.monotonic() < end:
            if read_busy(path) == want:
                return True
            time.sleep(0.005)
        return read_busy(path) == want

    context = rclpy.Context()
    rclpy.init(context=context)
    node = KeypointDetectorNode(node_name='busy_check', context=context,
                                parameter_overrides=[Parameter('static_image_mode', value=True)])
    report = BusyReport(node, str(path)).start(period=0.01)
    try:
        assert reaches((False, 0), 2.0)
        astro = data.astronaut()
        info = CameraInfo()
        info.header.stamp.sec = 5
        info.width, info.height = astro.shape[1], astro.shape[0]
        node._on_camera_info(info)
        assert reaches((True, 1), 2.0)
        img = Image()
        img.header.stamp.sec = 5
        img.height, img.width = astro.shape[:2]
        img.encoding, img.step = 'rgb8', 3 * astro.shape[1]
        img.data = astro.tobytes()
        node._on_image(img)
        assert node.counts == {'ok': 1}
        assert reaches((True, 0), BUSY_AFTER_IMAGE_S / 2)
        assert reaches((False, 0), BUSY_AFTER_IMAGE_S + 2.0)
    finally:
        report.stop()
        node.destroy_node()
        context.try_shutdown()
