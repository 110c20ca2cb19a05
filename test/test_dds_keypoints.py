"""A Keypoints2D published in one OS process arrives intact in another (real DDS, loopback only)."""

import json
import subprocess
import sys

from helpers import run_python

PUBLISHER = '''
import time, rclpy
from rclpy.qos import QoSProfile, ReliabilityPolicy
from physguide_msgs.msg import Keypoints2D
rclpy.init()
node = rclpy.create_node('kp_test_pub')
pub = node.create_publisher(Keypoints2D, 'kp_test', QoSProfile(depth=50, reliability=ReliabilityPolicy.RELIABLE))
deadline = time.monotonic() + 30
while pub.get_subscription_count() == 0 and time.monotonic() < deadline:
    time.sleep(0.05)
for i in range(20):
    m = Keypoints2D()
    m.header.stamp.sec, m.header.stamp.nanosec = 1000 + i, 123456789
    m.header.frame_id = 'camera_optical'
    m.layout = 'coco17'
    m.person_id = i
    m.x = [float(k) + 0.25 * i for k in range(17)]
    m.y = [480.0 - k for k in range(17)]
    m.confidence = [k / 16.0 for k in range(17)]
    m.image_width, m.image_height = 640, 480
    pub.publish(m)
    time.sleep(0.01)
time.sleep(1.0)
node.destroy_node()
rclpy.shutdown()
'''

SUBSCRIBER = '''
import json, time, rclpy
from rclpy.qos import QoSProfile, ReliabilityPolicy
from physguide_msgs.msg import Keypoints2D
rclpy.init()
node = rclpy.create_node('kp_test_sub')
got = []
node.create_subscription(Keypoints2D, 'kp_test', got.append,
                         QoSProfile(depth=50, reliability=ReliabilityPolicy.RELIABLE))
deadline = time.monotonic() + 40
while len(got) < 20 and time.monotonic() < deadline:
    rclpy.spin_once(node, timeout_sec=0.1)
print(json.dumps([dict(sec=m.header.stamp.sec, nsec=m.header.stamp.nanosec, frame=m.header.frame_id,
                       layout=m.layout, pid=m.person_id, x=list(m.x), y=list(m.y),
                       c=list(m.confidence), w=m.image_width, h=m.image_height) for m in got]))
'''


def test_keypoints_cross_processes_intact():
    sub = subprocess.Popen([sys.executable, '-c', SUBSCRIBER], stdout=subprocess.PIPE,
                           stderr=subprocess.PIPE, text=True)
    pub = run_python(PUBLISHER, timeout=60)
    out, err = sub.communicate(timeout=60)
    assert pub.returncode == 0, pub.stderr
    assert sub.returncode == 0, err
    got = json.loads(out.strip().splitlines()[-1])
    assert len(got) == 20
    for i, m in enumerate(got):
        assert (m['sec'], m['nsec'], m['frame'], m['layout'], m['pid']) == (1000 + i, 123456789,
                                                                           'camera_optical', 'coco17', i)
        assert m['x'] == [float(k) + 0.25 * i for k in range(17)]     # exact in float32
        assert m['y'] == [480.0 - k for k in range(17)]
        assert m['c'] == [k / 16.0 for k in range(17)]
        assert (m['w'], m['h']) == (640, 480)
