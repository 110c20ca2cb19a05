import numpy as np
import pytest

from physguide_perception.keypoints import (COCO17, CheckConfig, KeypointLayoutError, check_frame,
                                            layout_size, to_coco17)


def _frame(n=17, conf=0.9):
    rng = np.random.default_rng(0)
    x = rng.uniform(100, 500, n)
    y = rng.uniform(50, 400, n)
    return x, y, np.full(n, conf)


def test_mediapipe33_maps_named_landmarks_to_coco17():
    kp = np.zeros((33, 3))
    kp[:, 0] = np.arange(33)            # x encodes the MediaPipe index
    out = to_coco17('mediapipe33', kp)
    assert out.shape == (17, 3)
    # nose 0, left eye 2, right eye 5, left shoulder 11, right ankle 28
    assert out[COCO17.index('nose'), 0] == 0
    assert out[COCO17.index('left_eye'), 0] == 2
    assert out[COCO17.index('right_eye'), 0] == 5
    assert out[COCO17.index('left_shoulder'), 0] == 11
    assert out[COCO17.index('right_ankle'), 0] == 28


def test_body25_left_right_are_not_swapped():
    kp = np.zeros((25, 3))
    kp[:, 0] = np.arange(25)
    out = to_coco17('body25', kp)
    assert out[COCO17.index('left_shoulder'), 0] == 5    # BODY_25: 5 = LShoulder
    assert out[COCO17.index('right_shoulder'), 0] == 2   # 2 = RShoulder
    assert out[COCO17.index('left_ankle'), 0] == 14
    assert out[COCO17.index('right_eye'), 0] == 15


def test_unknown_layout_and_wrong_shape_raise():
    with pytest.raises(KeypointLayoutError, match='known: coco17'):
        layout_size('openpose18')
    with pytest.raises(KeypointLayoutError, match='33 keypoints'):
        to_coco17('mediapipe33', np.zeros((17, 3)))


def test_good_frame_passes_unchanged():
    x, y, c = _frame()
    v = check_frame('coco17', x, y, c, (640, 480), 2000, 1000)
    assert v.ok and v.reason == 'ok' and v.dropped == 0
    np.testing.assert_allclose(v.keypoints[:, 0], x)
    np.testing.assert_allclose(v.keypoints[:, 2], c)


@pytest.mark.parametrize('stamp,last,reason', [(1000, 1000, 'duplicate_stamp'),
                                               (900, 1000, 'out_of_order')])
def test_stamps_must_increase(stamp, last, reason):
    x, y, c = _frame()
    v = check_frame('coco17', x, y, c, (640, 480), stamp, last)
    assert not v.ok and v.reason == reason and v.keypoints is None


def test_nan_keypoints_are_dropped_not_passed_on():
    x, y, c = _frame()
    x[3] = np.nan
    y[4] = np.inf
    v = check_frame('coco17', x, y, c, (640, 480), 1, None)
    assert v.ok and v.dropped == 2
    assert v.keypoints[3, 2] == 0 and v.keypoints[4, 2] == 0
    assert np.all(np.isfinite(v.keypoints))


def test_too_many_nan_gives_low_confidence():
    x, y, c = _frame()
    x[:14] = np.nan
    v = check_frame('coco17', x, y, c, (640, 480), 1, None, CheckConfig(min_keypoints=6))
    assert not v.ok and v.reason == 'low_confidence' and '3 of 17' in v.message


@pytest.mark.parametrize('mutate,needle', [
    (lambda x, y, c: (x[:16], y, c), 'array lengths differ'),
    (lambda x, y, c: (x[:16], y[:16], c[:16]), 'has 17 keypoints, message has 16'),
    (lambda x, y, c: (x, y, c * 3), 'confidences outside'),
])
def test_malformed_frames_are_invalid_input(mutate, needle):
    x, y, c = mutate(*_frame())
    v = check_frame('coco17', x, y, c, (640, 480), 1, None)
    assert not v.ok and v.reason == 'invalid_input' and needle in v.message


def test_empty_frame_is_no_person_and_zero_image_is_invalid():
    assert check_frame('coco17', [], [], [], (640, 480), 1, None).reason == 'no_person'
    x, y, c = _frame()
    assert check_frame('coco17', x, y, c, (0, 480), 1, None).reason == 'invalid_input'
    assert check_frame('halpe99', x, y, c, (640, 480), 1, None).reason == 'invalid_input'


def test_points_far_outside_the_image_are_dropped():
    x, y, c = _frame()
    x[0] = 5000.0
    v = check_frame('coco17', x, y, c, (640, 480), 1, None)
    assert v.ok and v.dropped == 1 and v.keypoints[0, 2] == 0
