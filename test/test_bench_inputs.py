"""The bench's 60 Hz keypoint stream: the sample bag with a frame interpolated between each two."""

import numpy as np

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
