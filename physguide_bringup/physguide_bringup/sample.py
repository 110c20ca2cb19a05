"""The embedded sample input: a synthetic COCO-17 keypoint bag (ROS-free).

A 2D figure walking in place in a 640x480 image at 30 fps, with the faults a
real detector stream has, placed at fixed frames so that every run is the same:
frames with no person, a frame with NaN coordinates, one with a wrong array
length, a duplicated stamp and an out-of-order stamp. Messages are serialized
with rosbags' CDR writer, so that playing the bag also checks that rosbags and
rosidl agree on the wire format.

This plumbing sample stands in until the mocap pipeline provides a keypoint bag
rendered from a held-out motion capture clip.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from .bagio import BagWriter, typestore

WIDTH, HEIGHT, FPS = 640, 480, 30.0

# A standing figure, COCO-17 order, pixels (x right, y down), about 300 px tall.
_TEMPLATE = np.array([
    [320, 110], [328, 102], [312, 102], [338, 106], [302, 106],
    [350, 150], [290, 150], [362, 205], [278, 205], [366, 255], [274, 255],
    [338, 255], [302, 255], [342, 330], [298, 330], [344, 400], [296, 400],
], dtype=np.float64)

#: frame index -> fault injected there
FAULTS = {20: 'no_person', 21: 'no_person', 40: 'nan', 60: 'wrong_length',
          80: 'duplicate_stamp', 100: 'out_of_order'}


def figure(frame: int, rng: np.random.Generator) -> np.ndarray:
    """(17, 3) keypoints of the walking figure at ``frame``: x, y, confidence."""
    phase = 2 * np.pi * frame / 30.0
    kp = _TEMPLATE.copy()
    swing = 25 * np.sin(phase)
    kp[[9, 15], 0] += swing        # left wrist, left ankle forward
    kp[[10, 16], 0] -= swing
    kp[[7, 13], 0] += 0.5 * swing
    kp[[8, 14], 0] -= 0.5 * swing
    kp[:, 1] += 4 * np.abs(np.sin(phase))   # bob
    kp += rng.normal(0.0, 1.5, kp.shape)
    conf = np.clip(rng.normal(0.9, 0.05, 17), 0.0, 1.0)
    return np.column_stack([kp, conf])


def write_sample_bag(path: str | Path, frames: int = 150, seed: int = 0,
                     storage: str = 'mcap', start_s: int = 1_700_000_000) -> dict:
    """Write the sample bag (topics ``keypoints`` and ``camera_info``).

    Returns a summary: frames written and the fault of each faulty frame.
    """
    store = typestore()
    Keypoints2D = store.types['physguide_msgs/msg/Keypoints2D']
    CameraInfo = store.types['sensor_msgs/msg/CameraInfo']
    Header = store.types['std_msgs/msg/Header']
    Time = store.types['builtin_interfaces/msg/Time']
    RegionOfInterest = store.types['sensor_msgs/msg/RegionOfInterest']
    rng = np.random.default_rng(seed)
    f = 500.0
    faults = {}
    with BagWriter(path, storage) as bag:
        bag.add_topic('/keypoints', 'physguide_msgs/msg/Keypoints2D')
        bag.add_topic('/camera_info', 'sensor_msgs/msg/CameraInfo')
        prev_ns = None
        for i in range(frames):
            t_ns = start_s * 1_000_000_000 + int(round(i * 1e9 / FPS))
            fault = FAULTS.get(i)
            stamp_ns = t_ns
            if fault == 'duplicate_stamp' and prev_ns is not None:
                stamp_ns = prev_ns
            elif fault == 'out_of_order' and prev_ns is not None:
                stamp_ns = prev_ns - int(2e9 / FPS)
            header = Header(stamp=Time(sec=stamp_ns // 1_000_000_000, nanosec=stamp_ns % 1_000_000_000),
                            frame_id='camera_optical')
            kp = figure(i, rng)
            x, y, c = kp[:, 0], kp[:, 1], kp[:, 2]
            person = 0
            if fault == 'no_person':
                x = y = c = np.zeros(0)
                person = -1
            elif fault == 'nan':
                x = x.copy()
                x[5:12] = np.nan
            elif fault == 'wrong_length':
                x, y, c = x[:16], y[:16], c[:16]
            if fault:
                faults[i] = fault
            msg = Keypoints2D(header=header, layout='coco17', person_id=person,
                              x=np.asarray(x, np.float32), y=np.asarray(y, np.float32),
                              confidence=np.asarray(c, np.float32),
                              image_width=WIDTH, image_height=HEIGHT)
            bag.write('/keypoints', t_ns, store.serialize_cdr(msg, 'physguide_msgs/msg/Keypoints2D'))
            if i % 30 == 0:
                info = CameraInfo(
                    header=header, height=HEIGHT, width=WIDTH, distortion_model='plumb_bob',
                    d=np.zeros(5), k=np.array([f, 0, WIDTH / 2, 0, f, HEIGHT / 2, 0, 0, 1.0]),
                    r=np.eye(3).ravel(),
                    p=np.array([f, 0, WIDTH / 2, 0, 0, f, HEIGHT / 2, 0, 0, 0, 1.0, 0]),
                    binning_x=0, binning_y=0,
                    roi=RegionOfInterest(x_offset=0, y_offset=0, height=0, width=0, do_rectify=False))
                bag.write('/camera_info', t_ns, store.serialize_cdr(info, 'sensor_msgs/msg/CameraInfo'))
            prev_ns = stamp_ns
    return {'frames': frames, 'faults': faults}
