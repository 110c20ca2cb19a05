"""``physguide bag from-video``: a video file as a rosbag2 bag of images (ROS-free: OpenCV, rosbags).

Every decoded frame becomes one ``/image`` (sensor_msgs/Image, rgb8) and one
``/camera_info`` (sensor_msgs/CameraInfo) with the same stamp, and, on request,
one ``/keypoints`` (physguide_msgs/Keypoints2D, COCO-17; empty when nobody is
seen) and one ``/keypoints/world`` (physguide_msgs/Keypoints3D: the detector's own 3D,
MediaPipe's world landmarks) from the detector core that the ``keypoint_detector`` node runs.

Stamps are the video's frame times: ``start`` plus the frame's presentation
time (OpenCV's ``CAP_PROP_POS_MSEC``) less the first frame's, so the first
frame is at ``start``. Where the container gives no usable time (missing,
not increasing) a frame is placed one frame period after the previous one,
the period being 1 / the container's frame rate. A given ``fps`` overrides
both: frame k is at ``start + k / fps``.

The camera is a ROS camera_info YAML file (what camera_calibration writes)
for the video's resolution, or a distortion-free pinhole with the principal
point at the image centre and the given horizontal field of view.
"""

from __future__ import annotations

import math
import os
import sys
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .bagio import BagWriter, typestore

DEFAULT_FOV_DEG = 60.0
TOPICS = {'/image': 'sensor_msgs/msg/Image', '/camera_info': 'sensor_msgs/msg/CameraInfo',
          '/keypoints': 'physguide_msgs/msg/Keypoints2D', '/keypoints/world': 'physguide_msgs/msg/Keypoints3D'}
#: the topics only a bag with keypoints has
_DETECTOR_TOPICS = ('/keypoints', '/keypoints/world')


class VideoBagError(RuntimeError):
    """A video or camera file that cannot be used; the message says which and why."""


@dataclass(frozen=True)
class CameraModel:
    """The fields of a sensor_msgs/CameraInfo."""

    width: int
    height: int
    k: tuple[float, ...]                 #: 3x3 intrinsics, row-major
    d: tuple[float, ...]                 #: distortion coefficients
    r: tuple[float, ...]                 #: 3x3 rectification, row-major
    p: tuple[float, ...]                 #: 3x4 projection, row-major
    distortion_model: str = 'plumb_bob'

    @property
    def fx(self) -> float:
        return self.k[0]


def pinhole_from_fov(width: int, height: int, fov_deg: float = DEFAULT_FOV_DEG) -> CameraModel:
    """A distortion-free pinhole of ``fov_deg`` horizontal field of view, square pixels, principal
    point at the image centre."""
    if not 0.0 < fov_deg < 180.0:
        raise VideoBagError(f'field of view {fov_deg} deg: must lie between 0 and 180')
    f = 0.5 * width / math.tan(math.radians(fov_deg) / 2.0)
    cx, cy = width / 2.0, height / 2.0
    return CameraModel(int(width), int(height), (f, 0.0, cx, 0.0, f, cy, 0.0, 0.0, 1.0), (0.0,) * 5,
                       (1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0),
                       (f, 0.0, cx, 0.0, 0.0, f, cy, 0.0, 0.0, 0.0, 1.0, 0.0))


def _matrix(doc: dict, key: str, size: int, path, default=None) -> tuple[float, ...]:
    block = doc.get(key)
    if block is None:
        if default is None:
            raise VideoBagError(f'{path}: camera yaml has no {key}')
        return default
    values = block.get('data') if isinstance(block, dict) else block
    try:
        out = tuple(float(v) for v in values)
    except (TypeError, ValueError):
        raise VideoBagError(f'{path}: {key} must hold a list of numbers under "data"') from None
    if size and len(out) != size:
        raise VideoBagError(f'{path}: {key} has {len(out)} numbers, expected {size}')
    if not all(math.isfinite(v) for v in out):
        raise VideoBagError(f'{path}: {key} has a non-finite number')
    return out


def load_camera_yaml(path: str | os.PathLike) -> CameraModel:
    """A ROS camera_info YAML file (image_width, image_height, camera_matrix, distortion_model,
    distortion_coefficients, rectification_matrix, projection_matrix; the last three optional)."""
    import yaml
    path = Path(path)
    try:
        doc = yaml.safe_load(path.read_text())
    except FileNotFoundError:
        raise VideoBagError(f'{path}: no such camera yaml') from None
    except (OSError, UnicodeDecodeError) as err:
        raise VideoBagError(f'{path}: cannot read: {err}') from None
    except yaml.YAMLError as err:
        mark = getattr(err, 'problem_mark', None)
        at = f' (line {mark.line + 1})' if mark else ''
        raise VideoBagError(f'{path}: not valid YAML{at}') from None
    if not isinstance(doc, dict):
        raise VideoBagError(f'{path}: a camera yaml is a mapping with image_width, image_height, camera_matrix')
    try:
        width, height = int(doc['image_width']), int(doc['image_height'])
    except KeyError as err:
        raise VideoBagError(f'{path}: camera yaml has no {err.args[0]}') from None
    except (TypeError, ValueError):
        raise VideoBagError(f'{path}: image_width and image_height must be integers') from None
    if width <= 0 or height <= 0:
        raise VideoBagError(f'{path}: image size {width}x{height} is not positive')
    k = _matrix(doc, 'camera_matrix', 9, path)
    if k[0] <= 0 or k[4] <= 0:
        raise VideoBagError(f'{path}: camera_matrix focal lengths must be positive (fx {k[0]}, fy {k[4]})')
    d = _matrix(doc, 'distortion_coefficients', 0, path, default=(0.0,) * 5)
    r = _matrix(doc, 'rectification_matrix', 9, path, default=(1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0))
    p = _matrix(doc, 'projection_matrix', 12, path,
                default=(k[0], k[1], k[2], 0.0, k[3], k[4], k[5], 0.0, k[6], k[7], k[8], 0.0))
    model = doc.get('distortion_model', 'plumb_bob')
    if not isinstance(model, str) or not model:
        raise VideoBagError(f'{path}: distortion_model must be a name such as plumb_bob')
    return CameraModel(width, height, k, d, r, p, model)


@contextmanager
def _stderr_silenced():
    """Keep native libraries' log lines (FFmpeg probing a file, mediapipe's start-up) off stderr.

    Yields a text stream on the real stderr, for what we do want to show there (the progress bar)."""
    try:
        sys.stderr.flush()
        saved = os.dup(2)
    except (OSError, ValueError):
        yield sys.stderr
        return
    devnull = os.open(os.devnull, os.O_WRONLY)
    stream = os.fdopen(os.dup(saved), 'w', buffering=1)
    try:
        os.dup2(devnull, 2)
        yield stream
    finally:
        stream.close()
        os.dup2(saved, 2)
        os.close(saved)
        os.close(devnull)


def open_video(path: str | os.PathLike):
    """An opened ``cv2.VideoCapture``; raises :class:`VideoBagError` for a missing or unreadable file."""
    import cv2
    path = Path(path)
    if not path.exists():
        raise VideoBagError(f'{path}: no such video file')
    if not path.is_file():
        raise VideoBagError(f'{path}: not a file')
    if not os.access(path, os.R_OK):
        raise VideoBagError(f'{path}: permission denied')
    with _stderr_silenced():               # FFmpeg's own complaint; ours follows
        cap = cv2.VideoCapture(str(path))
        opened = cap.isOpened()
    if not opened:
        raise VideoBagError(f'{path}: cannot be read as a video (OpenCV found no decodable stream)')
    return cap


def _valid_rate(rate) -> bool:
    return rate is not None and math.isfinite(rate) and 0.0 < rate <= 1000.0


def read_frames(cap, fps: float | None = None, max_frames: int = 0):
    """Yield (index, time in s from the first frame, BGR frame) of an opened capture."""
    import cv2
    rate = float(cap.get(cv2.CAP_PROP_FPS))
    if fps is not None and not _valid_rate(fps):
        raise VideoBagError(f'--fps {fps}: must be a positive frame rate')
    first = prev = None
    k = 0
    while not max_frames or k < max_frames:
        ok, frame = cap.read()
        if not ok or frame is None:
            return
        if fps is not None:
            t = k / fps
        else:
            ms = float(cap.get(cv2.CAP_PROP_POS_MSEC))
            raw = ms / 1000.0 if math.isfinite(ms) and ms >= 0 else None
            if k == 0:
                first = raw            # None: the container has no frame times; count frames instead
                t = 0.0
            else:
                t = raw - first if raw is not None and first is not None else None
                if t is None or t <= prev:
                    if not _valid_rate(rate):
                        raise VideoBagError('the video gives neither frame times nor a frame rate; give --fps')
                    t = prev + 1.0 / rate
        prev = t
        yield k, t, frame
        k += 1


class VideoBagInterrupted(RuntimeError):
    """Conversion stopped by a signal at a frame boundary; the bag is closed and complete."""

    def __init__(self, message: str, frames: int, exit_code: int):
        super().__init__(message)
        self.frames, self.exit_code = frames, exit_code


def write_video_bag(video: str | os.PathLike, out: str | os.PathLike, *, fps: float | None = None,
                    camera: CameraModel | None = None, fov_deg: float = DEFAULT_FOV_DEG,
                    keypoints: bool = False, max_frames: int = 0, storage: str = 'mcap',
                    frame_id: str = 'camera_optical', start_s: float = 0.0, progress: bool = True,
                    detector_settings: dict | None = None) -> dict:
    """Write ``video`` as a bag at ``out``; returns a summary (frames, size, duration, fps, with_person)."""
    import cv2
    if max_frames < 0:
        raise VideoBagError(f'--max-frames {max_frames}: must be >= 0')
    if fps is not None and not _valid_rate(fps):
        raise VideoBagError(f'--fps {fps}: must be a positive frame rate')
    if not math.isfinite(start_s) or start_s < 0:
        raise VideoBagError(f'--start {start_s}: must be a time >= 0 s')
    if Path(out).exists():
        raise VideoBagError(f'{out}: already exists; choose a new output path')
    cap = open_video(video)
    try:
        width, height = int(cap.get(cv2.CAP_PROP_FRAME_WIDTH)), int(cap.get(cv2.CAP_PROP_FRAME_HEIGHT))
        if camera is not None and (camera.width, camera.height) != (width, height):
            raise VideoBagError(f'the camera yaml is for {camera.width}x{camera.height} images, '
                                f'the video is {width}x{height}')
        if camera is None:
            pinhole_from_fov(16, 16, fov_deg)      # a bad field of view fails before the bag is created
        total = int(cap.get(cv2.CAP_PROP_FRAME_COUNT))
        total = min(total, max_frames) if max_frames and total > 0 else (total if total > 0 else None)
        bar = dict(total=total, desc='from-video', unit='frame', disable=not progress)
        if keypoints:
            from physguide_perception.detector import make_detector
            # mediapipe logs from its own threads while it starts; keep that off the progress bar
            with _stderr_silenced() as stderr:
                detector = make_detector('mediapipe_pose', **(detector_settings or {}))
                summary = _write(cap, Path(out), storage, fps, camera, fov_deg, detector, max_frames, frame_id,
                                 int(round(start_s * 1e9)), dict(bar, file=stderr))
        else:
            summary = _write(cap, Path(out), storage, fps, camera, fov_deg, None, max_frames, frame_id,
                             int(round(start_s * 1e9)), dict(bar, file=sys.stderr))
    finally:
        cap.release()
    summary['video'] = str(video)
    return summary


def _write(cap, out: Path, storage, fps, camera, fov_deg, detector, max_frames, frame_id, start_ns, bar) -> dict:
    import cv2
    from tqdm import tqdm
    store = typestore()
    T = store.types
    Header, Time = T['std_msgs/msg/Header'], T['builtin_interfaces/msg/Time']
    roi = T['sensor_msgs/msg/RegionOfInterest'](x_offset=0, y_offset=0, height=0, width=0, do_rectify=False)
    info = None
    n = with_person = 0
    last_t = 0.0
    try:
        bag = BagWriter(out, storage)
    except BaseException:
        if detector is not None:
            detector.close()
        raise
    bar = tqdm(**bar)
    # Ctrl-C (SIGINT) and SIGTERM stop at a frame boundary: every frame in the bag is complete
    import signal
    import threading
    stop = []
    handlers = {}
    if threading.current_thread() is threading.main_thread():
        for sig in (signal.SIGINT, signal.SIGTERM):
            handlers[sig] = signal.signal(sig, lambda signum, _frame: stop.append(signum))
    try:
        with bag:
            for topic, msgtype in TOPICS.items():
                if topic not in _DETECTOR_TOPICS or detector is not None:
                    bag.add_topic(topic, msgtype)
            for k, t, bgr in read_frames(cap, fps, max_frames):
                if stop:
                    break
                height, width = bgr.shape[:2]
                if info is None:
                    camera = camera or pinhole_from_fov(width, height, fov_deg)
                    if camera.width != width or camera.height != height:
                        raise VideoBagError(f'frames are {width}x{height}, the camera is for '
                                            f'{camera.width}x{camera.height}')
                    info = dict(height=height, width=width, distortion_model=camera.distortion_model,
                                d=np.array(camera.d, np.float64), k=np.array(camera.k, np.float64),
                                r=np.array(camera.r, np.float64), p=np.array(camera.p, np.float64),
                                binning_x=0, binning_y=0, roi=roi)
                elif (width, height) != (info['width'], info['height']):
                    raise VideoBagError(f'frame {k} is {width}x{height}, earlier frames are '
                                        f'{info["width"]}x{info["height"]}')
                t_ns = start_ns + int(round(t * 1e9))
                header = Header(stamp=Time(sec=t_ns // 1_000_000_000, nanosec=t_ns % 1_000_000_000),
                                frame_id=frame_id)
                rgb = cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB)
                image = T['sensor_msgs/msg/Image'](header=header, height=height, width=width, encoding='rgb8',
                                                   is_bigendian=0, step=3 * width, data=rgb.reshape(-1))
                bag.write('/image', t_ns, store.serialize_cdr(image, TOPICS['/image']))
                ci = T['sensor_msgs/msg/CameraInfo'](header=header, **info)
                bag.write('/camera_info', t_ns, store.serialize_cdr(ci, TOPICS['/camera_info']))
                if detector is not None:
                    kp = detector.detect(rgb)
                    if kp is None:
                        x = y = c = np.zeros(0, np.float32)
                        person = -1
                    else:
                        x, y, c = (kp[:, i].astype(np.float32) for i in range(3))
                        person = 0
                        with_person += 1
                    msg = T['physguide_msgs/msg/Keypoints2D'](
                        header=header, layout='coco17', person_id=person, x=x, y=y, confidence=c,
                        image_width=width, image_height=height)
                    bag.write('/keypoints', t_ns, store.serialize_cdr(msg, TOPICS['/keypoints']))
                    world = detector.last_world if kp is not None else None
                    wx, wy, wz, wc = ((world[:, i].astype(np.float32) for i in range(4)) if world is not None
                                      else (np.zeros(0, np.float32),) * 4)
                    msg3 = T['physguide_msgs/msg/Keypoints3D'](
                        header=header, layout='coco17', person_id=person if world is not None else -1,
                        x=wx, y=wy, z=wz, confidence=wc, source='mediapipe_pose world landmarks')
                    bag.write('/keypoints/world', t_ns, store.serialize_cdr(msg3, TOPICS['/keypoints/world']))
                n += 1
                last_t = t
                bar.update(1)
    finally:
        for sig, old in handlers.items():
            signal.signal(sig, old)
        bar.close()
        if detector is not None:
            detector.close()
    if stop:
        raise VideoBagInterrupted(f'interrupted ({signal.Signals(stop[0]).name}): {out} holds the first {n} frames, '
                                  'each complete (image, camera_info' + (', keypoints)' if detector is not None else ')'),
                                  n, 128 + int(stop[0]))
    if n == 0:
        import shutil
        shutil.rmtree(out, ignore_errors=True)
        raise VideoBagError('no frame could be decoded')
    return {'frames': n, 'width': info['width'], 'height': info['height'], 'duration_s': last_t,
            'fps': (n - 1) / last_t if last_t > 0 else float('nan'), 'fx': camera.fx,
            'keypoints': detector is not None, 'with_person': with_person, 'out': str(out)}
