"""Conversions between physguide_msgs messages and numpy arrays (no rclpy import)."""

from __future__ import annotations

import numpy as np


def stamp_to_ns(stamp) -> int:
    """builtin_interfaces/Time -> integer nanoseconds."""
    return int(stamp.sec) * 1_000_000_000 + int(stamp.nanosec)


def keypoints_msg_to_arrays(msg):
    """Keypoints2D -> (x, y, confidence) float64 arrays, (width, height), stamp in ns."""
    return (np.asarray(msg.x, dtype=np.float64), np.asarray(msg.y, dtype=np.float64),
            np.asarray(msg.confidence, dtype=np.float64),
            (int(msg.image_width), int(msg.image_height)), stamp_to_ns(msg.header.stamp))


def coco17_to_keypoints_msg(header, keypoints: np.ndarray, image_size, person_id: int = 0):
    """(17, 3) COCO-17 array + header -> Keypoints2D."""
    from physguide_msgs.msg import Keypoints2D
    msg = Keypoints2D()
    msg.header = header
    msg.layout = 'coco17'
    msg.person_id = int(person_id)
    kp = np.asarray(keypoints, dtype=np.float32)
    msg.x, msg.y, msg.confidence = kp[:, 0].tolist(), kp[:, 1].tolist(), kp[:, 2].tolist()
    msg.image_width, msg.image_height = int(image_size[0]), int(image_size[1])
    return msg


def image_msg_to_rgb(msg) -> np.ndarray:
    """sensor_msgs/Image (rgb8, bgr8 or mono8) -> (H, W, 3) uint8 RGB; raises
    :class:`physguide_perception.detector.ImageError` (reason bad_encoding or bad_image)."""
    from .detector import image_to_rgb
    return image_to_rgb(msg.data, msg.width, msg.height, msg.step, msg.encoding)


def empty_keypoints_msg(header, image_size):
    """The explicit 'no person' Keypoints2D: layout coco17, empty arrays, person_id -1."""
    from physguide_msgs.msg import Keypoints2D
    msg = Keypoints2D()
    msg.header = header
    msg.layout = 'coco17'
    msg.person_id = -1
    msg.image_width, msg.image_height = int(image_size[0]), int(image_size[1])
    return msg


def world_to_keypoints3d_msg(header, world: np.ndarray | None, person_id: int = 0,
                             source: str = 'mediapipe_pose world landmarks'):
    """(17, 4) COCO-17 x, y, z (m, person-centred, camera axes), confidence + header ->
    Keypoints3D; ``None`` gives the explicit 'no person' message (empty arrays, person_id -1)."""
    from physguide_msgs.msg import Keypoints3D
    msg = Keypoints3D()
    msg.header = header
    msg.layout = 'coco17'
    msg.source = source
    if world is None:
        msg.person_id = -1
        return msg
    w = np.asarray(world, dtype=np.float32)
    if w.shape != (17, 4):
        raise ValueError(f'world keypoints must be (17, 4), got {w.shape}')
    msg.person_id = int(person_id)
    msg.x, msg.y, msg.z, msg.confidence = (w[:, i].tolist() for i in range(4))
    return msg


def keypoints3d_msg_to_array(msg) -> np.ndarray | None:
    """Keypoints3D -> (17, 4) float64 x, y, z, confidence; None for a 'no person' message or
    arrays of the wrong length."""
    arrays = [np.asarray(getattr(msg, k), dtype=np.float64) for k in ('x', 'y', 'z', 'confidence')]
    if msg.person_id < 0 or any(len(a) != 17 for a in arrays):
        return None
    return np.stack(arrays, axis=1)
