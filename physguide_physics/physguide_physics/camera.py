"""The camera model (ROS-free): a pinhole camera in the ROS optical convention (x right, y down,
z forward) with its pose in the world (z up, floor at z = 0). Used by the synthetic observations
(:mod:`.synth`), the estimator's features and sampling, and the nodes."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class Camera:
    """A pinhole camera: intrinsics and its pose in the world (z up, floor at 0)."""

    width: int
    height: int
    fx: float
    fy: float
    cx: float
    cy: float
    rotation: np.ndarray      #: (3, 3) world -> camera optical frame
    position: np.ndarray      #: (3,) camera centre in the world

    @property
    def K(self) -> np.ndarray:
        return np.array([[self.fx, 0, self.cx], [0, self.fy, self.cy], [0, 0, 1.0]])

    @property
    def translation(self) -> np.ndarray:
        """t of x_cam = R x_world + t."""
        return -self.rotation @ self.position

    def to_camera(self, points: np.ndarray) -> np.ndarray:
        """(..., 3) world -> (..., 3) optical frame."""
        return np.asarray(points) @ self.rotation.T + self.translation

    def to_world(self, points: np.ndarray) -> np.ndarray:
        """(..., 3) optical frame -> (..., 3) world."""
        return np.asarray(points) @ self.rotation + self.position

    def normalize(self, uv: np.ndarray) -> np.ndarray:
        """(..., 2) pixels -> normalized image coordinates ((u - cx) / fx, (v - cy) / fy)."""
        uv = np.asarray(uv, dtype=np.float64)
        return np.stack([(uv[..., 0] - self.cx) / self.fx, (uv[..., 1] - self.cy) / self.fy], -1)

    def project(self, points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(..., 3) world points -> (..., 2) pixels and (...) depth (z in the optical frame)."""
        pc = self.to_camera(points)
        z = pc[..., 2]
        safe = np.where(np.abs(z) < 1e-9, 1e-9, z)
        uv = np.stack([self.fx * pc[..., 0] / safe + self.cx, self.fy * pc[..., 1] / safe + self.cy], -1)
        return uv, z

    def camera_info(self) -> dict:
        """Fields of sensor_msgs/CameraInfo (plumb_bob, no distortion)."""
        k = self.K
        p = np.hstack([k, np.zeros((3, 1))])
        return {'width': self.width, 'height': self.height, 'distortion_model': 'plumb_bob',
                'd': np.zeros(5), 'k': k.ravel(), 'r': np.eye(3).ravel(), 'p': p.ravel()}


def look_at(position: np.ndarray, target: np.ndarray, roll: float = 0.0) -> np.ndarray:
    """World -> optical rotation of a camera at ``position`` looking at ``target`` (z up world)."""
    fwd = np.asarray(target, float) - np.asarray(position, float)
    fwd /= np.linalg.norm(fwd)
    right = np.cross(fwd, [0.0, 0.0, 1.0])
    if np.linalg.norm(right) < 1e-6:
        right = np.array([1.0, 0.0, 0.0])
    right /= np.linalg.norm(right)
    down = np.cross(fwd, right)
    rot = np.stack([right, down, fwd])                 # rows: camera x, y, z in world
    c, s = np.cos(roll), np.sin(roll)
    roll_m = np.array([[c, -s, 0], [s, c, 0], [0, 0, 1.0]])
    return roll_m @ rot


