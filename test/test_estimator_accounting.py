"""motion_estimator accounts for every frame under load and failure (real DDS, real processes):
a burst of 500 keypoint messages gives 500 statuses (processed, or `dropped` with the reason when
the queue is full), and a dead tracker makes frames fail fast with `tracker_unavailable` until the
tracker is back, when tracking resumes."""

import yaml
from rclpy.serialization import deserialize_message, serialize_message

from helpers import feed_and_count, start_physguide, stop, wait_for_nodes

from physguide_bringup.bagio import BagWriter, read_messages
from physguide_bringup.demo import SAMPLE as SAMPLE_BAG, SAMPLE_BODY
from physguide_bringup.msgtypes import message_class

TOPICS = {'/keypoints': 'keypoints', '/camera_info': 'camera_info', '/ground_truth/camera_pose': 'camera_pose'}
STATUS = {'motion/status': 'physguide_msgs/msg/TrackingStatus'}


def _bag(path, frames: int, offset_s: float = 0.0):
    """The shipped sample's keypoints repeated to ``frames`` frames at 30 Hz from ``offset_s``,
    with its camera_info and camera pose once at the start."""
    msgs = list(read_messages(SAMPLE_BAG, list(TOPICS)))
    kps = [m for m in msgs if m.topic == '/keypoints']
    with BagWriter(path) as bag:
        for m in msgs:
            bag.add_topic(m.topic, m.msgtype)
        t0 = int(offset_s * 1e9)
        for m in msgs:
            if m.topic != '/keypoints':
                bag.write(m.topic, t0, m.data)
                break
        for m in msgs:
            if m.topic == '/ground_truth/camera_pose':
                bag.write(m.topic, t0, m.data)
                break
        cls = message_class(kps[0].msgtype)
        for i in range(frames):
            msg = deserialize_message(kps[i % len(kps)].data, cls)
            ns = t0 + round(i * 1e9 / 30.0) + 1_000_000
            msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(ns, 1_000_000_000)
            bag.write('/keypoints', ns, serialize_message(msg))
    return path


def _graph(path, nodes, params):
    cfg = {'graph': {'name': 'accounting', 'nodes': [{'name': n, 'executable': n} for n in nodes]}}
    cfg.update({n: {'ros__parameters': p} for n, p in params.items()})
    path.write_text(yaml.safe_dump(cfg))
    return path


def _run(tmp_path, name, nodes, params):
    return start_physguide('run', '-c', str(_graph(tmp_path / f'{name}.yaml', nodes, params)))


def test_a_burst_of_500_frames_gives_500_statuses(tmp_path):
    bag = _bag(tmp_path / 'burst', 500)
    body = str(SAMPLE_BODY)
    for max_queue, name in ((1000, 'all_taken'), (40, 'overflow')):
        proc = _run(tmp_path, name, ['motion_estimator', 'physics_tracker'],
                    {'motion_estimator': {'body': body, 'max_queue': max_queue}, 'physics_tracker': {'body': body}})
        try:
            wait_for_nodes('motion_estimator', 'physics_tracker')
            got = feed_and_count(bag, TOPICS, STATUS, done={'motion/status': 500}, clock_topic='/keypoints',
                                 subscribers={'/keypoints': 1, '/camera_info': 1}, rate_hz=1e6, timeout=180)
        finally:
            code, _, err = stop(proc)
        assert code == 0 and 'Traceback' not in err, err[-3000:]
        c, u, r = got['counts'], got['unique_stamps'], got['reasons']['motion/status']
        assert c['motion/status'] == u['motion/status'] == 500, got
        if max_queue == 1000:
            assert r.get('dropped', 0) == 0 and r.get('ok', 0) >= 400, r
        else:       # the worker cannot keep up with a burst: the frames beyond the queue are dropped, visibly
            assert r.get('dropped', 0) >= 100 and r.get('ok', 0) > 0, r
            assert 'frames are dropped' in err


def test_a_dead_tracker_fails_frames_fast_and_tracking_resumes(tmp_path):
    body = str(SAMPLE_BODY)
    n = 129
    bags = [_bag(tmp_path / f'part{i}', n, offset_s=10.0 * i) for i in range(3)]
    estimator = _run(tmp_path, 'estimator', ['motion_estimator'],
                     {'motion_estimator': {'body': body, 'track_timeout_s': 3.0, 'tracker_retry_s': 0.5}})
    tracker = _run(tmp_path, 'tracker1', ['physics_tracker'], {'physics_tracker': {'body': body}})
    try:
        wait_for_nodes('motion_estimator', 'physics_tracker')
        first = feed_and_count(bags[0], TOPICS, STATUS, done={'motion/status': n}, clock_topic='/keypoints',
                               subscribers={'/keypoints': 1, '/camera_info': 1})
        code, _, err = stop(tracker)
        assert code == 0, err[-2000:]
        # 129 frames at 30 Hz: with a wait of 3 s per estimate they would take minutes to answer;
        # failing fast, every one is answered before this feeder's 60 s are up
        dead = feed_and_count(bags[1], TOPICS, STATUS, done={'motion/status': n}, clock_topic='/keypoints',
                              subscribers={'/keypoints': 1, '/camera_info': 1}, timeout=60)
        tracker = _run(tmp_path, 'tracker2', ['physics_tracker'], {'physics_tracker': {'body': body}})
        wait_for_nodes('physics_tracker')
        back = feed_and_count(bags[2], TOPICS, STATUS, done={'motion/status': n}, clock_topic='/keypoints',
                              subscribers={'/keypoints': 1, '/camera_info': 1})
    finally:
        for proc in (tracker, estimator):
            code, _, err = stop(proc)
            assert code == 0 and 'Traceback' not in err, err[-3000:]
    for got in (first, dead, back):
        assert got['counts']['motion/status'] == got['unique_stamps']['motion/status'] == n, got
    assert first['reasons']['motion/status'].get('ok', 0) >= 0.8 * n, first
    assert dead['reasons']['motion/status'] == {'tracker_unavailable': n}, dead
    assert back['reasons']['motion/status'].get('ok', 0) >= 0.7 * n, back
    assert 'tracker down' in err and 'tracker back' in err


def test_processes_mode_drains_until_the_estimator_is_done(tmp_path):
    """`physguide run --processes`: a bag played 20 times faster than real time leaves the
    estimator seconds of work when the player ends; the graph runs until it is done (drain_s is
    only 0.5 s) and the recorder holds a status for every frame."""
    from physguide_msgs.msg import TrackingStatus
    bag = _bag(tmp_path / 'fast', 300)
    body = str(SAMPLE_BODY)
    nodes = ['bag_recorder', 'physics_tracker', 'motion_estimator', 'bag_player']
    cfg = {'graph': {'name': 'drain', 'stop_when_finished': ['bag_player'], 'drain_s': 0.5, 'drain_max_s': 120.0,
                     'nodes': [{'name': n, 'executable': n} for n in nodes]},
           'bag_recorder': {'ros__parameters': {'output': str(tmp_path / 'out'), 'qos_depth': 1000,
                                                'topics': ['motion/status']}},
           'physics_tracker': {'ros__parameters': {'body': body}},
           'motion_estimator': {'ros__parameters': {'body': body}},
           'bag_player': {'ros__parameters': {'bag': str(bag), 'rate': 20.0, 'wait_for_subscribers': True,
                                              'wait_for_topics': ['/keypoints', '/camera_info', '/motion/status'],
                                              'topics': list(TOPICS)}}}
    cfg['graph']['nodes'][2]['remappings'] = {'camera_pose': 'ground_truth/camera_pose'}
    path = tmp_path / 'drain.yaml'
    path.write_text(yaml.safe_dump(cfg))
    from helpers import physguide
    res = physguide('run', '--processes', '-c', str(path), timeout=300)
    assert res.returncode == 0, res.stderr[-3000:]
    statuses = [deserialize_message(m.data, TrackingStatus)
                for m in read_messages(tmp_path / 'out', ['/motion/status'])]
    stamps = {(s.header.stamp.sec, s.header.stamp.nanosec) for s in statuses}
    assert len(statuses) == len(stamps) == 300, (len(statuses), len(stamps))
    assert 'drain_max_s' not in res.stderr
