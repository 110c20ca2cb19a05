"""The bench's inputs: its 60 Hz keypoint stream (the sample bag with a frame interpolated between each
two) and its `--set` overrides (each to the node it names)."""

import numpy as np
import pytest

from physguide_bringup.bagio import read_messages, typestore
from physguide_bringup.bench_graph import write_faster_bag
from physguide_bringup.demo import SAMPLE


def _keypoints(bag):
    store = typestore()
    return [store.deserialize_cdr(m.data, m.msgtype) for m in read_messages(bag, ['/keypoints'])]


def test_the_60hz_stream_interpolates_between_the_30hz_frames(tmp_path):
    src = _keypoints(SAMPLE)
    n = write_faster_bag(SAMPLE, tmp_path / 'fast', 2)
    fast = _keypoints(tmp_path / 'fast')
    assert n == len(fast) == 2 * len(src) - 1
    ns = np.array([m.header.stamp.sec * 10**9 + m.header.stamp.nanosec for m in fast])
    assert np.all(np.diff(ns) > 0)
    src_ns = np.array([m.header.stamp.sec * 10**9 + m.header.stamp.nanosec for m in src])
    np.testing.assert_array_equal(ns[::2], src_ns)               # every source frame, as it was
    np.testing.assert_allclose(ns[1::2], (src_ns[:-1] + src_ns[1:]) / 2, atol=1)
    for k in range(len(src) - 1):
        a, b, mid = src[k], src[k + 1], fast[2 * k + 1]
        np.testing.assert_array_equal(fast[2 * k].x, a.x)
        if len(a.x) and len(b.x):
            np.testing.assert_allclose(mid.x, (a.x + b.x) / 2, rtol=1e-6)
            np.testing.assert_allclose(mid.y, (a.y + b.y) / 2, rtol=1e-6)
            np.testing.assert_array_equal(mid.confidence, np.minimum(a.confidence, b.confidence))


def test_set_overrides_reach_the_node_they_name():
    from physguide_bringup.bench_graph import _graph, split_overrides
    cfg = _graph(SAMPLE, None, 1.0, {'stride': 3, 'motion_estimator.lookahead': 1,
                                     'physics_tracker.stance_foot': 1.0}, False)
    est = cfg['motion_estimator']['ros__parameters']
    trk = cfg['physics_tracker']['ros__parameters']
    assert (est['stride'], est['lookahead']) == (3, 1) and 'stance_foot' not in est
    assert trk['stance_foot'] == 1.0 and 'stride' not in trk and trk['publish_tf'] is False
    assert split_overrides({}) == {'motion_estimator': {}, 'physics_tracker': {}}
    for bad in ({'bag_player.rate': 2.0}, {'physics_tracker.': 1}):
        with pytest.raises(ValueError, match='motion_estimator and physics_tracker'):
            split_overrides(bad)


def test_bench_graph_refuses_a_parameter_of_another_node_before_it_starts():
    from helpers import physguide
    res = physguide('bench', 'graph', '--no-images', '--set', 'bag_player.rate=2')
    assert res.returncode == 1 and 'bag_player.rate: only parameters of' in res.stderr, res.stderr
    res = physguide('bench', 'graph', '--no-images', '--set', 'stride')
    assert res.returncode == 1 and 'expected PARAM=VALUE' in res.stderr, res.stderr
