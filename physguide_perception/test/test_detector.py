"""The detector core on real photographs (scikit-image's test images), with the network blocked."""

import socket
import urllib.request

import cv2
import numpy as np
import pytest
from skimage import data

from physguide_perception.detector import (DetectorError, ImageError, MediaPipeConfig, MediaPipePoseDetector,
                                           image_to_rgb, make_detector, mediapipe_model_path)
from physguide_perception.keypoints import COCO17

IDX = {name: i for i, name in enumerate(COCO17)}
FACE = ('nose', 'left_eye', 'right_eye', 'left_ear', 'right_ear')

# Hand-checked boxes (x0, y0, x1, y1) in the 512 x 512 astronaut photograph: her face
# (hairline to chin, ear to ear) and her shoulders (the top of the orange suit, either side
# of the helmet ring). The figure fills the left and centre of the image, x < 370; the
# flag, the shuttle and the helmet on the right are not her.
FACE_BOX = (160, 60, 300, 175)
SHOULDER_BOX = (60, 180, 360, 320)
FIGURE_X = (0, 370)


def _inside(p, box):
    return box[0] <= p[0] <= box[2] and box[1] <= p[1] <= box[3]


def _no_network(*_args, **_kwargs):
    raise OSError('network access attempted')


@pytest.fixture(scope='module')
def static_detector():
    """A static-mode detector built and first run with every Python network path blocked."""
    mp = pytest.MonkeyPatch()
    mp.setattr(socket.socket, 'connect', _no_network)
    mp.setattr(socket, 'create_connection', _no_network)
    mp.setattr(urllib.request, 'urlopen', _no_network)
    try:
        det = MediaPipePoseDetector(MediaPipeConfig(static_image_mode=True))
        first = det.detect(data.astronaut())
    finally:
        mp.undo()
    yield det, first
    det.close()


def test_astronaut_found_with_keypoints_inside_the_figure(static_detector):
    det, kp = static_detector
    assert kp is not None and kp.shape == (17, 3)
    assert np.all((kp[:, 2] >= 0) & (kp[:, 2] <= 1))
    for name in FACE:
        p = kp[IDX[name]]
        assert p[2] >= 0.5 and _inside(p, FACE_BOX), (name, p)
    for name in ('left_shoulder', 'right_shoulder'):
        p = kp[IDX[name]]
        assert p[2] >= 0.5 and _inside(p, SHOULDER_BOX), (name, p)
    # she faces the camera: her left is on the image's right
    assert kp[IDX['left_shoulder'], 0] > kp[IDX['right_shoulder'], 0] + 100
    assert kp[IDX['left_eye'], 0] > kp[IDX['right_eye'], 0]
    # her hips are below the frame's bottom edge: placed below the shoulders, within her width
    for name in ('left_hip', 'right_hip'):
        p = kp[IDX[name]]
        assert p[1] > kp[IDX['left_shoulder'], 1] + 150 and FIGURE_X[0] < p[0] < FIGURE_X[1], (name, p)
    seen = kp[kp[:, 2] >= 0.5]
    assert len(seen) >= 7 and np.all((seen[:, 0] >= FIGURE_X[0]) & (seen[:, 0] <= FIGURE_X[1]))
    assert np.all((seen[:, 1] >= 0) & (seen[:, 1] <= 512))


def test_static_mode_is_deterministic(static_detector):
    det, first = static_detector
    again = det.detect(data.astronaut())
    np.testing.assert_array_equal(again, first)


def test_bgr8_and_mono8_give_the_same_person(static_detector):
    det, ref = static_detector
    rgb = data.astronaut()
    h, w = rgb.shape[:2]
    bgr = image_to_rgb(np.ascontiguousarray(rgb[:, :, ::-1]).tobytes(), w, h, 3 * w, 'bgr8')
    np.testing.assert_array_equal(bgr, rgb)
    np.testing.assert_array_equal(det.detect(bgr), ref)
    gray = cv2.cvtColor(rgb, cv2.COLOR_RGB2GRAY)
    mono = det.detect(image_to_rgb(gray.tobytes(), w, h, w, 'mono8'))
    assert mono is not None
    both = (ref[:, 2] >= 0.5) & (mono[:, 2] >= 0.5)
    assert both[[IDX[n] for n in FACE + ('left_shoulder', 'right_shoulder')]].all()
    dist = np.linalg.norm(mono[:, :2] - ref[:, :2], axis=1)
    shoulders = np.linalg.norm(ref[IDX['left_shoulder'], :2] - ref[IDX['right_shoulder'], :2])
    assert dist[[IDX[n] for n in FACE]].max() < 10.0, dist            # pixels, in a 512 px image
    assert dist[both].mean() < 0.1 * shoulders, dist[both]


@pytest.mark.parametrize('image', ['grey', 'coins'])
def test_no_person_gives_none(static_detector, image):
    det, _ = static_detector
    if image == 'grey':
        rgb = np.full((480, 640, 3), 128, np.uint8)
    else:
        rgb = cv2.cvtColor(data.coins(), cv2.COLOR_GRAY2RGB)
    assert det.detect(rgb) is None


def _track(shifts, **settings):
    crop = data.astronaut()[:480]
    with make_detector('mediapipe_pose', static_image_mode=False, **settings) as det:
        noses = []
        for s in shifts:
            frame = np.full((480, 640, 3), 110, np.uint8)
            frame[:, s:s + 512] = crop
            kp = det.detect(frame)
            assert kp is not None
            noses.append(kp[IDX['nose'], :2])
        det.reset()
        assert det.detect(np.full((480, 640, 3), 110, np.uint8)) is None
    return np.array(noses)


def test_video_mode_follows_the_person_across_frames():
    """Tracking mode on a 640x480 sequence of the astronaut moving right by 12 px per frame:
    unsmoothed, the nose moves with her; smoothed, it lags behind but moves the same way."""
    shifts = np.array([0, 12, 24, 36, 48])
    raw = _track(shifts, smooth_landmarks=False)
    moved = raw[:, 0] - raw[0, 0]
    assert np.all(np.abs(moved - shifts) < 6.0), moved
    assert np.all(np.abs(raw[:, 1] - raw[0, 1]) < 6.0), raw
    smooth = _track(shifts, smooth_landmarks=True)
    lagged = smooth[:, 0] - smooth[0, 0]
    assert np.all(np.diff(lagged) > 0) and np.all(lagged[1:] < shifts[1:] + 1.0), lagged


def test_image_to_rgb_handles_strides_and_rejects_bad_input():
    rng = np.random.default_rng(0)
    img = rng.integers(0, 256, (4, 5, 3), dtype=np.uint8)
    padded = np.zeros((4, 20), np.uint8)
    padded[:, :15] = img.reshape(4, 15)
    np.testing.assert_array_equal(image_to_rgb(padded.tobytes(), 5, 4, 20, 'rgb8'), img)
    with pytest.raises(ImageError) as err:
        image_to_rgb(bytes(40), 5, 4, 10, 'yuv422')
    assert err.value.reason == 'bad_encoding' and 'yuv422' in str(err.value)
    for args in ((bytes(10), 5, 4, 15, 'rgb8'),      # too little data
                 (bytes(60), 5, 4, 10, 'rgb8'),      # step shorter than a row
                 (b'', 0, 0, 0, 'mono8')):           # empty
        with pytest.raises(ImageError) as err:
            image_to_rgb(*args)
        assert err.value.reason == 'bad_image'


def test_settings_are_checked_and_missing_models_refused():
    with pytest.raises(DetectorError, match='unknown detector'):
        make_detector('openpose')
    with pytest.raises(DetectorError, match='min_detection_confidence'):
        make_detector(min_detection_confidence=1.5)
    with pytest.raises(DetectorError, match='unexpected keyword'):
        make_detector(model='x')
    import os
    if os.path.isfile(mediapipe_model_path(0)):
        pytest.skip('this mediapipe install has the lite model')
    with pytest.raises(DetectorError, match=r'not in the installed mediapipe package \(shipped: 1\)'):
        MediaPipePoseDetector(MediaPipeConfig(model_complexity=0))


def test_a_region_chooses_whom_to_look_at(static_detector):
    from physguide_perception.detector import DetectorError, crop_box, detect_in_region
    static_detector, _ = static_detector
    astro = data.astronaut()
    wide = np.full((512, 1024, 3), 40, np.uint8)
    wide[:, 512:] = astro                                    # the person in the right half only
    full = static_detector.detect(wide)
    assert full is not None
    assert detect_in_region(static_detector, wide, [0.0, 0.0, 0.5, 1.0]) is None       # nobody on the left
    right = detect_in_region(static_detector, wide, [0.5, 0.0, 1.0, 1.0])
    assert right is not None and (right[right[:, 2] > 0.5, 0] > 512).all()             # whole-image pixels
    face = slice(0, 5)                                        # the face (the body below is cut off here)
    assert np.abs(right[face, :2] - full[face, :2]).max() < 12.0
    assert crop_box(100, 50, [0, 0, 1, 1]) is None and crop_box(100, 50, []) is None
    assert crop_box(100, 50, [0.25, 0.5, 0.75, 1.0]) == (25, 25, 75, 50)
    with pytest.raises(DetectorError, match='fractions'):
        crop_box(100, 50, [0.5, 0.0, 0.4, 1.0])


def test_whom_to_follow_among_several_people(static_detector):
    """Two people (the astronaut, and the astronaut at 60 % near the centre): both are found, and
    the policy picks the tallest or the one nearest the centre."""
    import cv2
    from physguide_perception.detector import choose_person, find_people, grow_box, person_box
    static_detector, _ = static_detector
    astro = data.astronaut()
    img = np.full((600, 1400, 3), 60, np.uint8)
    img[44:556, 850:1362] = astro                                       # large, on the right
    img[250:550, 550:850] = cv2.resize(astro, (300, 300))               # small, at the centre
    people = find_people(static_detector, img, max_people=3)
    assert len(people) == 2
    centres = sorted(float(np.mean(person_box(kp)[[0, 2]])) for kp in people)
    assert centres[0] < 850 < centres[1]                                # one each
    largest = person_box(choose_person(people, 'largest', 1400, 600))
    centre = person_box(choose_person(people, 'centre', 1400, 600))
    assert largest[0] > 850 and centre[2] < 850
    assert grow_box(np.array([100.0, 100.0, 140.0, 300.0]), 0.5, 1400, 600) == (20, 0, 220, 400)
    with pytest.raises(DetectorError, match='follow'):
        choose_person(people, 'nearest', 1400, 600)
