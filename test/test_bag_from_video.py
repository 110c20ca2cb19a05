"""`physguide bag from-video`: a small generated video becomes a bag with one image and camera_info per frame."""

import math

import cv2
import numpy as np
import pytest
from skimage import data

from helpers import physguide

from physguide_bringup.bagio import bag_info, read_messages, typestore
from physguide_bringup.videobag import VideoBagError, load_camera_yaml, pinhole_from_fov, write_video_bag

FRAMES, FPS, W, H = 12, 15.0, 320, 240


def _video(path, fourcc='MJPG', frames=FRAMES, fps=FPS):
    """The astronaut (scaled to 240 rows) walking right over a grey 320x240 canvas, 4 px per frame."""
    astro = cv2.cvtColor(cv2.resize(data.astronaut(), (240, 240), interpolation=cv2.INTER_AREA), cv2.COLOR_RGB2BGR)
    writer = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*fourcc), fps, (W, H))
    assert writer.isOpened()
    for k in range(frames):
        frame = np.full((H, W, 3), 120, np.uint8)
        frame[:, 4 * k:4 * k + 240] = astro
        writer.write(frame)
    writer.release()
    return path


def _decode(bag, topic):
    store = typestore()
    return [store.deserialize_cdr(m.data, m.msgtype) for m in read_messages(bag, [topic])]


def _stamp_ns(msg):
    return msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec


@pytest.fixture(scope='module')
def video(tmp_path_factory):
    return _video(tmp_path_factory.mktemp('video') / 'walk.avi')


def test_cli_writes_one_image_camera_info_and_keypoints_per_frame(video, tmp_path):
    out = tmp_path / 'bag'
    res = physguide('bag', 'from-video', str(video), '-o', str(out), '--keypoints', '--no-progress')
    assert res.returncode == 0, res.stderr[-3000:]
    assert f'{FRAMES} frames of {W}x{H}' in res.stdout
    counts = {t.name: t.count for t in bag_info(out).topics}
    assert counts == {'/image': FRAMES, '/camera_info': FRAMES, '/keypoints': FRAMES, '/keypoints/world': FRAMES}
    images, infos, kps = (_decode(out, t) for t in ('/image', '/camera_info', '/keypoints'))
    want = [round(k * 1e9 / FPS) for k in range(FRAMES)]
    for msgs in (images, infos, kps):
        assert [abs(_stamp_ns(m) - w) <= 1000 for m, w in zip(msgs, want)] == [True] * FRAMES
    assert [m.log_time_ns for m in read_messages(out, ['/image'])] == [_stamp_ns(m) for m in images]
    first = images[0]
    assert (first.width, first.height, first.encoding, first.step) == (W, H, 'rgb8', 3 * W)
    assert first.header.frame_id == 'camera_optical'
    pixels = np.asarray(first.data).reshape(H, W, 3)
    assert abs(int(pixels[10, 300, 0]) - 120) <= 6                     # the grey canvas right of the figure
    assert pixels[200, 60, 0] > pixels[200, 60, 2] + 60                  # her orange suit is red in RGB order
    fx = 0.5 * W / math.tan(math.radians(30.0))                            # default 60 deg horizontal
    assert np.allclose(infos[0].k, [fx, 0, W / 2, 0, fx, H / 2, 0, 0, 1])
    assert (infos[0].width, infos[0].height) == (W, H)
    # the detector (video mode) sees her in every frame; her nose moves right with her
    assert all(m.layout == 'coco17' and m.person_id == 0 and len(m.x) == 17 for m in kps)
    nose = np.array([m.x[0] for m in kps])
    assert np.all((nose > 60) & (nose < 200))
    assert 20 < nose[-1] - nose[0] < 60                                    # 44 px of motion
    assert 'with a person' in res.stdout and f'({FRAMES} with a person)' in res.stdout
    # the detector's own 3D of the same frames: metric, origin between the hips, same stamps
    worlds = _decode(out, '/keypoints/world')
    assert [_stamp_ns(m) for m in worlds] == [_stamp_ns(m) for m in kps]
    for m in worlds:
        xyz = np.array([m.x, m.y, m.z]).T
        assert m.person_id == 0 and m.layout == 'coco17' and xyz.shape == (17, 3) and len(m.confidence) == 17
        assert np.abs(xyz[11:13].mean(axis=0)).max() < 0.05 and xyz[0, 1] < xyz[11, 1] - 0.3


def test_fps_override_max_frames_sqlite_and_camera_yaml(video, tmp_path):
    cam = tmp_path / 'camera.yaml'
    cam.write_text(f'image_width: {W}\nimage_height: {H}\ncamera_name: test\n'
                   'camera_matrix: {rows: 3, cols: 3, data: [300.0, 0, 161.5, 0, 302.0, 119.5, 0, 0, 1]}\n'
                   'distortion_model: plumb_bob\n'
                   'distortion_coefficients: {rows: 1, cols: 5, data: [0.1, -0.05, 0, 0, 0]}\n')
    out = tmp_path / 'bag'
    s = write_video_bag(video, out, fps=30.0, camera=load_camera_yaml(cam), max_frames=5, storage='sqlite3',
                        start_s=100.0, progress=False)
    assert s['frames'] == 5 and bag_info(out).storage == 'sqlite3'
    infos = _decode(out, '/camera_info')
    assert [_stamp_ns(m) for m in infos] == [100_000_000_000 + round(k * 1e9 / 30) for k in range(5)]
    assert list(infos[0].k) == [300.0, 0, 161.5, 0, 302.0, 119.5, 0, 0, 1]
    assert list(infos[0].d) == [0.1, -0.05, 0, 0, 0]
    assert list(infos[0].p) == [300.0, 0, 161.5, 0, 0, 302.0, 119.5, 0, 0, 0, 1, 0]
    assert not {'/keypoints', '/keypoints/world'} & {t.name for t in bag_info(out).topics}


def test_mp4_frame_times(tmp_path):
    path = _video(tmp_path / 'walk.mp4', fourcc='mp4v', frames=6, fps=25.0)
    out = tmp_path / 'bag'
    write_video_bag(path, out, progress=False, fov_deg=90.0)
    infos = _decode(out, '/camera_info')
    assert [abs(_stamp_ns(m) - round(k * 1e9 / 25)) <= 1000 for k, m in enumerate(infos)] == [True] * 6
    assert abs(infos[0].k[0] - W / 2) < 1e-9                               # 90 deg: fx = half the width


def test_bad_inputs_give_one_line_and_exit_1(tmp_path, video):
    res = physguide('bag', 'from-video', str(tmp_path / 'missing.mp4'), '-o', str(tmp_path / 'b1'))
    assert res.returncode == 1
    assert res.stderr.strip().splitlines() == [f'physguide bag from-video: error: {tmp_path / "missing.mp4"}: '
                                               'no such video file']
    junk = tmp_path / 'junk.mp4'
    junk.write_bytes(b'this is not a video' * 50)
    res = physguide('bag', 'from-video', str(junk), '-o', str(tmp_path / 'b2'))
    assert res.returncode == 1 and len(res.stderr.strip().splitlines()) == 1, res.stderr
    assert 'cannot be read as a video' in res.stderr
    bad_cam = tmp_path / 'cam.yaml'
    bad_cam.write_text('image_width: 320\nimage_height: 240\ncamera_matrix: {data: [1, 2, 3]}\n')
    res = physguide('bag', 'from-video', str(video), '-o', str(tmp_path / 'b3'), '--camera-info', str(bad_cam))
    assert res.returncode == 1 and len(res.stderr.strip().splitlines()) == 1, res.stderr
    assert 'camera_matrix has 3 numbers, expected 9' in res.stderr
    assert not (tmp_path / 'b1').exists() and not (tmp_path / 'b2').exists() and not (tmp_path / 'b3').exists()


def test_camera_yaml_checks(tmp_path):
    cam = tmp_path / 'c.yaml'
    for text, needle in (('image_width: 640\n', 'no image_height'),
                         ('image_width: 640\nimage_height: 480\n', 'no camera_matrix'),
                         ('image_width: 640\nimage_height: 480\ncamera_matrix: {data: [0, 0, 1, 0, 1, 1, 0, 0, 1]}\n',
                          'focal lengths must be positive'),
                         ('image_width: [\n', 'not valid YAML')):
        cam.write_text(text)
        with pytest.raises(VideoBagError, match=needle):
            load_camera_yaml(cam)
    cam.write_text('image_width: 640\nimage_height: 480\ncamera_matrix: {data: [500, 0, 320, 0, 500, 240, 0, 0, 1]}\n')
    with pytest.raises(VideoBagError, match='camera yaml is for 640x480 images, the video is 320x240'):
        write_video_bag(_video(tmp_path / 'v.avi', frames=2), tmp_path / 'bag', camera=load_camera_yaml(cam),
                        progress=False)
    with pytest.raises(VideoBagError, match='field of view'):
        pinhole_from_fov(W, H, 180.0)


class _TimelessCapture:
    """A capture whose container reports no frame times (as some streams do): only a rate, or nothing."""

    def __init__(self, frames, rate):
        self.left, self.rate = frames, rate

    def read(self):
        self.left -= 1
        return (self.left >= 0), np.zeros((4, 4, 3), np.uint8)

    def get(self, prop):
        return {cv2.CAP_PROP_FPS: self.rate, cv2.CAP_PROP_POS_MSEC: -1.0}.get(prop, 0.0)


def test_frames_without_times_are_counted_at_the_container_rate():
    from physguide_bringup.videobag import read_frames
    assert [t for _k, t, _f in read_frames(_TimelessCapture(4, 20.0))] == pytest.approx([0.0, 0.05, 0.1, 0.15])
    assert [t for _k, t, _f in read_frames(_TimelessCapture(3, 0.0), fps=10.0)] == [0.0, 0.1, 0.2]
    with pytest.raises(VideoBagError, match='give --fps'):
        list(read_frames(_TimelessCapture(3, 0.0)))


def test_video_bag_played_through_the_detector_node(video, tmp_path):
    """from-video's bag through bag_player -> keypoint_detector -> bag_recorder over DDS: one keypoints
    and one status per frame at the frame's stamp, the same keypoints as from-video --keypoints."""
    bag = tmp_path / 'images'
    write_video_bag(video, bag, keypoints=True, progress=False)
    out = tmp_path / 'out'
    graph = tmp_path / 'graph.yaml'
    graph.write_text(f'''
graph:
  name: video_replay
  stop_when_finished: [bag_player]
  drain_s: 3.5                    # longer than Fast DDS's 3 s heartbeat; then while the detector is busy
  nodes:
    - {{name: bag_recorder, executable: bag_recorder}}
    - {{name: keypoint_detector, executable: keypoint_detector, remappings: {{keypoints: detected}}}}
    - {{name: bag_player, executable: bag_player}}
bag_recorder:
  ros__parameters:
    output: {out}
    topics: [detected, keypoints/detector_status, keypoints/world]
bag_player:
  ros__parameters:
    bag: {bag}
    topics: [/image, /camera_info]
    wait_for_subscribers: true
    wait_for_topics: [image, detected, keypoints/detector_status, keypoints/world]   # the detector subscribes to
    wait_timeout: 60.0            # its input, the recorder to its outputs (a loaded machine starts them slowly)
    start_delay: 1.0
keypoint_detector:
  ros__parameters:
    image_reliable: true
    image_qos_depth: 100          # keep every image even when the detector falls behind (busy machine)
''')
    res = physguide('run', '-c', str(graph), '--processes', timeout=120)
    assert res.returncode == 0, res.stderr[-3000:]
    detected, status, offline = _decode(out, '/detected'), _decode(out, '/keypoints/detector_status'), \
        _decode(bag, '/keypoints')
    assert [_stamp_ns(m) for m in detected] == [_stamp_ns(m) for m in status] == [_stamp_ns(m) for m in offline]
    assert len(detected) == FRAMES and {m.reason for m in status} == {'ok'}
    # the 3D keypoints round trip: node -> DDS -> recorder's bag, equal to from-video's
    worlds, offline_worlds = _decode(out, '/keypoints/world'), _decode(bag, '/keypoints/world')
    assert [_stamp_ns(m) for m in worlds] == [_stamp_ns(m) for m in offline_worlds] == [_stamp_ns(m) for m in offline]
    for live, pre in zip(worlds, offline_worlds):
        assert live.person_id == pre.person_id == 0 and live.source == pre.source
        for axis in ('x', 'y', 'z', 'confidence'):
            np.testing.assert_allclose(getattr(live, axis), getattr(pre, axis), atol=1e-4)
    for live, pre in zip(detected, offline):
        assert (live.image_width, live.image_height) == (W, H)
        np.testing.assert_allclose(live.x, pre.x, atol=1e-3)
        np.testing.assert_allclose(live.y, pre.y, atol=1e-3)
