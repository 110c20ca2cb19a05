"""2D keypoint layouts, conversion to COCO-17, and per-frame input checks (ROS-free).

COCO-17 is the layout on the wire (``physguide_msgs/Keypoints2D``, layout
``coco17``). Detectors that emit other layouts are converted here:
MediaPipe Pose (33 landmarks), Halpe-26 (COCO-17 plus 9) and OpenPose BODY_25.

:func:`check_frame` decides, for one frame, whether it can be used and why
not; every frame gets a verdict, so that no frame is dropped silently.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

COCO17 = (
    'nose', 'left_eye', 'right_eye', 'left_ear', 'right_ear',
    'left_shoulder', 'right_shoulder', 'left_elbow', 'right_elbow',
    'left_wrist', 'right_wrist', 'left_hip', 'right_hip',
    'left_knee', 'right_knee', 'left_ankle', 'right_ankle',
)

#: For each layout: number of keypoints and, for each COCO-17 keypoint, its index in the layout.
_TO_COCO17: dict[str, tuple[int, tuple[int, ...]]] = {
    'coco17': (17, tuple(range(17))),
    # MediaPipe Pose landmarks: 0 nose, 2/5 eyes, 7/8 ears, 11-16 arms, 23-28 legs
    'mediapipe33': (33, (0, 2, 5, 7, 8, 11, 12, 13, 14, 15, 16, 23, 24, 25, 26, 27, 28)),
    # Halpe-26 starts with the COCO-17 order
    'halpe26': (26, tuple(range(17))),
    # OpenPose BODY_25: 0 nose, 1 neck, 2-4 right arm, 5-7 left arm, 8 mid hip,
    # 9-11 right leg, 12-14 left leg, 15/16 right/left eye, 17/18 right/left ear
    'body25': (25, (0, 16, 15, 18, 17, 5, 2, 6, 3, 7, 4, 12, 9, 13, 10, 14, 11)),
}

LAYOUTS = tuple(_TO_COCO17)


class KeypointLayoutError(ValueError):
    """Unknown layout or wrong number of keypoints for a layout."""


def layout_size(layout: str) -> int:
    """Number of keypoints of ``layout``."""
    try:
        return _TO_COCO17[layout][0]
    except KeyError:
        raise KeypointLayoutError(
            f'unknown keypoint layout {layout!r}; known: {", ".join(LAYOUTS)}') from None


def to_coco17(layout: str, keypoints: np.ndarray) -> np.ndarray:
    """Convert ``keypoints`` (K, 3) = x, y, confidence in ``layout`` to COCO-17 (17, 3)."""
    n = layout_size(layout)
    kp = np.asarray(keypoints, dtype=np.float64)
    if kp.shape != (n, 3):
        raise KeypointLayoutError(f'layout {layout} has {n} keypoints, got array of shape {kp.shape}')
    return kp[list(_TO_COCO17[layout][1])].copy()


#: The detection rule, one for the keypoints_check node and the estimator (which was trained and
#: evaluated with it): a keypoint counts as seen at or above MIN_CONFIDENCE, and a detection with
#: fewer than MIN_KEYPOINTS seen keypoints is not used (status ``low_confidence``).
MIN_CONFIDENCE = 0.05
MIN_KEYPOINTS = 8


@dataclass(frozen=True)
class CheckConfig:
    """Thresholds of :func:`check_frame` (defaults: the detection rule above)."""

    min_confidence: float = MIN_CONFIDENCE   #: a keypoint counts as seen at or above this confidence
    min_keypoints: int = MIN_KEYPOINTS       #: fewer seen keypoints than this: reason ``low_confidence``
    margin: float = 0.5           #: keypoints further outside the image than this fraction of its size are dropped


@dataclass(frozen=True)
class FrameCheck:
    """Verdict on one frame."""

    ok: bool                  #: usable
    reason: str               #: ok, no_person, invalid_input, duplicate_stamp, out_of_order, low_confidence
    message: str              #: detail for logs
    keypoints: np.ndarray | None   #: (17, 3) COCO-17 x, y, confidence after clean-up; None unless usable
    dropped: int = 0          #: keypoints whose confidence was zeroed (non-finite or far outside the image)


def check_frame(layout: str, x, y, confidence, image_size: tuple[int, int],
                stamp_ns: int, last_stamp_ns: int | None,
                config: CheckConfig = CheckConfig()) -> FrameCheck:
    """Check one frame of keypoints.

    ``x``, ``y``, ``confidence`` are sequences of one length; ``image_size`` is
    (width, height); ``last_stamp_ns`` is the stamp of the previous accepted or
    rejected frame of the stream (None for the first). Non-finite coordinates
    and non-finite confidences zero that keypoint's confidence (counted in
    ``dropped``); inconsistent lengths, an unknown layout, confidences outside
    [0, 1] or a zero image size reject the frame.
    """
    def reject(reason, message):
        return FrameCheck(False, reason, message, None)

    if last_stamp_ns is not None:
        if stamp_ns == last_stamp_ns:
            return reject('duplicate_stamp', f'stamp {stamp_ns} ns repeats the previous frame')
        if stamp_ns < last_stamp_ns:
            return reject('out_of_order', f'stamp {stamp_ns} ns is older than the previous {last_stamp_ns} ns')
    x, y, c = (np.asarray(v, dtype=np.float64).ravel() for v in (x, y, confidence))
    if len(x) == len(y) == len(c) == 0:
        return reject('no_person', 'no person in this frame')
    if not (len(x) == len(y) == len(c)):
        return reject('invalid_input', f'array lengths differ: x {len(x)}, y {len(y)}, confidence {len(c)}')
    try:
        n = layout_size(layout)
    except KeypointLayoutError as err:
        return reject('invalid_input', str(err))
    if len(x) != n:
        return reject('invalid_input', f'layout {layout} has {n} keypoints, message has {len(x)}')
    width, height = image_size
    if width <= 0 or height <= 0:
        return reject('invalid_input', f'image size {width}x{height} is not positive')
    c = np.where(np.isfinite(c), c, 0.0)
    if np.any(c < -1e-6) or np.any(c > 1 + 1e-6):
        return reject('invalid_input', f'confidences outside [0, 1]: min {c.min():.3g}, max {c.max():.3g}')
    c = np.clip(c, 0.0, 1.0)
    bad = ~(np.isfinite(x) & np.isfinite(y))
    mx, my = config.margin * width, config.margin * height
    outside = (x < -mx) | (x > width + mx) | (y < -my) | (y > height + my)
    drop = (bad | outside) & (c > 0)
    c = np.where(bad | outside, 0.0, c)
    x = np.where(bad, 0.0, x)
    y = np.where(bad, 0.0, y)
    kp = to_coco17(layout, np.stack([x, y, c], axis=1))
    seen = int(np.sum(kp[:, 2] >= config.min_confidence))
    if seen < config.min_keypoints:
        return FrameCheck(False, 'low_confidence',
                          f'{seen} of 17 keypoints at confidence >= {config.min_confidence} '
                          f'(need {config.min_keypoints})', None, int(drop.sum()))
    msg = f'{int(drop.sum())} keypoints dropped (non-finite or outside the image)' if drop.any() else ''
    return FrameCheck(True, 'ok', msg, kp, int(drop.sum()))
