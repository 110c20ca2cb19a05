"""Bag round trip over real DDS: record what `physguide bag play` publishes, compare with the source.

Every message of each physguide_msgs type plus sensor_msgs/Image and JointState
must arrive with every field equal (decoded with rclpy; the CDR bytes may
differ in trailing alignment padding), with its stamp, none lost and none
reordered, in both storage formats.
"""

import json
from pathlib import Path

import pytest
import yaml
from rclpy.serialization import deserialize_message, serialize_message

from helpers import physguide, start_physguide, stop, wait_until

from physguide_bringup.bagio import BagWriter, bag_info, read_messages
from physguide_bringup.msgtypes import message_class

N = 12
T0 = 1_700_000_000 * 10**9


def _messages():
    from geometry_msgs.msg import Point
    from physguide_msgs.msg import Contact, ContactArray, HumanMotion, Keypoints2D, TrackingStatus
    from sensor_msgs.msg import Image, JointState

    def header(m, i):
        m.header.stamp.sec, m.header.stamp.nanosec = divmod(T0 + i * 33_333_333, 10**9)
        m.header.frame_id = 'world'
        return m

    out = {name: [] for name in ('keypoints', 'motion', 'contact', 'contacts', 'status', 'image', 'joints')}
    for i in range(N):
        k = header(Keypoints2D(layout='coco17', person_id=i, image_width=640, image_height=480), i)
        k.x, k.y, k.confidence = [i + 0.5] * 17, [2.0 * i] * 17, [0.5] * 17
        out['keypoints'].append(('/rt/keypoints', 'physguide_msgs/msg/Keypoints2D', k))
        m = header(HumanMotion(joint_names=['pelvis', 'left_hip']), i)
        m.positions = [Point(x=float(i), y=0.0, z=0.9), Point(x=float(i), y=0.1, z=0.85)]
        m.root_pose.orientation.w = 1.0
        m.rotations_6d = [1.0, 0, 0, 0, 1.0, 0] * 2
        out['motion'].append(('/rt/motion', 'physguide_msgs/msg/HumanMotion', m))
        c = Contact(body_name=f'left_foot_{i}', in_contact=bool(i % 2), normal_force=400.0 + i)
        c.normal.z = 1.0
        out['contact'].append(('/rt/contact', 'physguide_msgs/msg/Contact', c))
        out['contacts'].append(('/rt/contacts', 'physguide_msgs/msg/ContactArray',
                                header(ContactArray(contacts=[c, c]), i)))
        out['status'].append(('/rt/status', 'physguide_msgs/msg/TrackingStatus',
                              header(TrackingStatus(success=True, tracking_error=0.01 * i, resets=i,
                                                    reason='ok'), i)))
        img = header(Image(height=48, width=64, encoding='rgb8', step=64 * 3), i)
        img.data = bytes([(i * 7 + j) % 256 for j in range(48 * 64 * 3)])
        out['image'].append(('/rt/image', 'sensor_msgs/msg/Image', img))
        js = header(JointState(name=['a', 'b', 'c']), i)
        js.position = [0.1 * i, -0.2 * i, 0.3]
        out['joints'].append(('/rt/joint_states', 'sensor_msgs/msg/JointState', js))
    return out


def _write_source(path, storage):
    msgs = _messages()
    expected = {}
    with BagWriter(path, storage) as bag:
        for stream in msgs.values():
            topic, msgtype, _ = stream[0]
            bag.add_topic(topic, msgtype)
        for i in range(N):                      # interleaved, 10 ms apart
            for j, stream in enumerate(msgs.values()):
                topic, msgtype, msg = stream[i]
                data = serialize_message(msg)
                bag.write(topic, T0 + (i * len(msgs) + j) * 10_000_000, data)
                expected.setdefault(topic, []).append((msgtype, data))
    return expected


@pytest.mark.parametrize('storage', ['mcap', 'sqlite3'])
def test_play_record_round_trip(tmp_path, storage):
    source_storage = 'sqlite3' if storage == 'mcap' else 'mcap'
    expected = _write_source(tmp_path / 'source', source_storage)
    topics = sorted(expected)
    rec = start_physguide('bag', 'record', '-o', str(tmp_path / 'rec'), '--storage', storage, *topics)
    try:
        play = physguide('bag', 'play', str(tmp_path / 'source'), '--wait-for-subscribers', timeout=90)
        assert play.returncode == 0, play.stderr
        assert 'Traceback' not in play.stderr
    finally:
        # let the last messages land, then stop the recorder cleanly (it finalises the bag)
        wait_until(lambda: False, timeout=1.0)
        code, _, err = stop(rec)
    assert code == 0, err
    info = bag_info(tmp_path / 'rec')
    assert info.storage == storage
    got = {}
    for m in read_messages(tmp_path / 'rec'):
        got.setdefault(m.topic, []).append(m.data)
    assert sorted(got) == topics
    for topic in topics:
        assert len(got[topic]) == N, f'{topic}: {len(got[topic])} of {N} arrived'
        msgtype = expected[topic][0][0]
        cls = message_class(msgtype)
        want = [deserialize_message(d, cls) for _, d in expected[topic]]
        have = [deserialize_message(d, cls) for d in got[topic]]
        for i, (a, b) in enumerate(zip(want, have)):
            assert a == b, f'{topic}: message {i} differs or is out of order'
    # stamps, decoded with rclpy from the recorded bytes, are the original ones in order
    from sensor_msgs.msg import Image
    stamps = [deserialize_message(d, Image).header.stamp for d in got['/rt/image']]
    ns = [s.sec * 10**9 + s.nanosec for s in stamps]
    assert ns == [T0 + i * 33_333_333 for i in range(N)]


def test_recorded_bag_carries_rosidl_type_hashes(tmp_path):
    """The recorder registers physguide_msgs so that metadata names their rosidl type hashes."""
    from physguide_bringup.bagio import typestore
    expected = _write_source(tmp_path / 'source', 'mcap')
    meta = yaml.safe_load((tmp_path / 'source' / 'metadata.yaml').read_text())
    topics = meta['rosbag2_bagfile_information']['topics_with_message_count']
    share = Path(__file__).resolve().parents[1] / '.venv' / 'share' / 'physguide_msgs' / 'msg'
    if not share.is_dir():
        pytest.skip('physguide_msgs not installed in .venv')
    hashes = {}
    for t in topics:
        md = t['topic_metadata']
        if md['type'].startswith('physguide_msgs/'):
            gen = json.loads((share / (md['type'].split('/')[-1] + '.json')).read_text())
            hashes[md['type']] = gen['type_hashes'][0]['hash_string']
            assert md['type_description_hash'] == hashes[md['type']]
    assert len(hashes) == 5 and len(expected) == 7
    assert typestore() is typestore()


def test_a_second_ctrl_c_does_not_cut_the_recording_short(tmp_path):
    """A terminal's Ctrl-C reaches every process of the group, and ros2 launch signals its nodes
    again: the recorder still finishes its bag (metadata written, messages readable)."""
    import signal
    import time
    from physguide_bringup.bagio import bag_info
    rec = start_physguide('bag', 'record', '-o', str(tmp_path / 'rec'), '/clock', '/joint_states', '/tf')
    time.sleep(4.0)                                         # started and subscribed
    rec.send_signal(signal.SIGINT)
    time.sleep(0.005)                                       # (without the guard: no metadata at 2-10 ms,
    rec.send_signal(signal.SIGINT)                          # killed by the signal at 50 ms and more)
    code, _out, err = stop(rec, timeout=30)
    assert code == 0, err[-2000:]
    assert (tmp_path / 'rec' / 'metadata.yaml').is_file(), err[-2000:]
    assert bag_info(tmp_path / 'rec').topics is not None
