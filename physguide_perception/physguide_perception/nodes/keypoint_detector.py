"""keypoint_detector: camera images -> COCO-17 keypoints, one result per image.

Subscribes ``image`` (sensor_msgs/Image: rgb8, bgr8 or mono8) and, optionally,
``camera_info`` (sensor_msgs/CameraInfo). Runs a 2D detector
(:mod:`physguide_perception.detector`; default MediaPipe Pose with the model
inside the mediapipe wheel) and publishes, for every image it receives:

* ``keypoints`` (physguide_msgs/Keypoints2D, layout ``coco17``, the image's
  header): the person's keypoints in pixels with confidences; an explicit
  empty message (no keypoints, ``person_id`` -1) when there is no person or the
  image cannot be used;
* ``keypoints/world`` (physguide_msgs/Keypoints3D, the image's header): the
  detector's own 3D estimate of the same person (MediaPipe's world landmarks:
  metric, origin between the hips, camera axes), or the explicit empty message;
  ``publish_world`` false turns it off;
* ``keypoints/detector_status`` (physguide_msgs/TrackingStatus, the image's
  header): reason ``ok``, ``no_person``, ``bad_encoding`` (an encoding other
  than rgb8, bgr8, mono8), ``bad_image`` (size, step and data disagree),
  ``detector_error`` or ``dropped`` (below).

So every image yields exactly one keypoints and one status message. The node counts as busy
(a graph that drains after its input ends waits for it) while it works on an image, for
``BUSY_AFTER_IMAGE_S`` after one, and while camera_info has announced images it has not had yet. An image that never
reaches the node (a detector slower than the camera: the image queue keeps only the newest
``image_qos_depth``) is accounted for through its camera_info, which comes with every image of a
ROS camera driver and is kept longer: a camera_info whose image has not arrived by the time a
later image is processed, or by ``drop_after_s`` after it came, gets a ``dropped`` status with
its stamp (no keypoints message). When a
camera_info has arrived and its size differs from the image's (a scaled
stream), the keypoints are scaled to the camera_info's pixel grid, so they
match its intrinsics, and image_width/height are the camera_info's.

Images use the sensor-data profile by default (best effort, shallow queue: a
detector slower than the camera skips to the newest frame); keypoints and
status are reliable, which both reliable and best-effort subscribers accept.
"""

from __future__ import annotations

import time
from collections import deque

import numpy as np
from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor
from rclpy.node import Node
from physguide_physics.node_runtime import CheckedParameters
from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import CameraInfo, Image

from physguide_msgs.msg import Keypoints2D, Keypoints3D, TrackingStatus

from ..conversions import (coco17_to_keypoints_msg, empty_keypoints_msg, image_msg_to_rgb, stamp_to_ns,
                           world_to_keypoints3d_msg)
from ..detector import (DETECTORS, FOLLOW, DetectorError, ImageError, choose_person, crop_box, detect_in_region,
                        find_people, grow_box, make_detector, person_box)

_UNIT = [FloatingPointRange(from_value=0.0, to_value=1.0)]

#: after an image the node stays busy this long: more images may still be queued (a detector behind its camera)
BUSY_AFTER_IMAGE_S = 1.0


class KeypointDetectorNode(CheckedParameters, Node):

    def __init__(self, *, node_name: str = 'keypoint_detector', **kwargs):
        super().__init__(node_name, **kwargs)
        d = self.declare_parameter
        d('detector', 'mediapipe_pose', ParameterDescriptor(
            description=f'detector implementation: {", ".join(sorted(DETECTORS))}', read_only=True))
        d('static_image_mode', False, ParameterDescriptor(
            description='true: detect afresh in every image; false: track the person across frames (video)',
            read_only=True))
        d('model_complexity', 1, ParameterDescriptor(
            description='MediaPipe landmark model: 0 lite, 1 full, 2 heavy (the mediapipe wheel ships 1)',
            integer_range=[IntegerRange(from_value=0, to_value=2)], read_only=True))
        d('smooth_landmarks', True, ParameterDescriptor(
            description='temporal smoothing of the landmarks (video mode)', read_only=True))
        d('min_detection_confidence', 0.5, ParameterDescriptor(
            description='person detector score needed to report a person', floating_point_range=_UNIT,
            read_only=True))
        d('min_tracking_confidence', 0.5, ParameterDescriptor(
            description='landmark score needed to keep tracking in video mode (below: detect again)',
            floating_point_range=_UNIT, read_only=True))
        d('image_reliable', False, ParameterDescriptor(
            description='reliable QoS on image and camera_info (false: sensor-data best effort, which also '
                        'receives from reliable publishers)', read_only=True))
        d('image_qos_depth', 5, ParameterDescriptor(
            description='image queue depth (older images are skipped when the detector falls behind)',
            integer_range=[IntegerRange(from_value=1, to_value=1000)], read_only=True))
        d('qos_depth', 100, ParameterDescriptor(description='keypoints and status queue depth (reliable)',
                                                read_only=True))
        d('publish_world', True, ParameterDescriptor(
            description='also publish the detector\'s 3D keypoints (keypoints/world) for every image',
            read_only=True))
        d('region', [0.0, 0.0, 1.0, 1.0], ParameterDescriptor(
            description='the part of the image to look for the person in (x0 y0 x1 y1, fractions of the image): '
                        'whom to follow when several people are in view; keypoints stay in the whole image\'s pixels',
            read_only=True))
        d('follow', 'detector', ParameterDescriptor(
            description='whom to follow when several people are in view: detector (the detector\'s own '
                        'choice), largest (the tallest), centre (nearest the image centre); largest and centre '
                        'look for up to max_people when the person is found again, then follow that one',
            read_only=True))
        d('max_people', 3, ParameterDescriptor(description='people looked for when choosing whom to follow',
                                               integer_range=[IntegerRange(from_value=1, to_value=10)],
                                               read_only=True))
        d('switch_distance', 1.0, ParameterDescriptor(
            description='a detection whose box centre lies this many box heights from the last one, or whose box '
                        'is less than half or more than twice as tall, is another person: person_id goes up by one '
                        'and the image\'s status is person_switched (the estimator restarts its track)',
            read_only=True))
        d('drop_after_s', 5.0, ParameterDescriptor(
            description='a camera_info whose image has not come this long after it counts its image dropped',
            read_only=True))
        p = self.get_parameter
        settings = dict(static_image_mode=bool(p('static_image_mode').value),
                        model_complexity=int(p('model_complexity').value),
                        smooth_landmarks=bool(p('smooth_landmarks').value),
                        min_detection_confidence=float(p('min_detection_confidence').value),
                        min_tracking_confidence=float(p('min_tracking_confidence').value))
        self._static = settings['static_image_mode']

        image_qos = QoSProfile(
            history=HistoryPolicy.KEEP_LAST, depth=int(p('image_qos_depth').value),
            reliability=ReliabilityPolicy.RELIABLE if p('image_reliable').value else ReliabilityPolicy.BEST_EFFORT)
        out_qos = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=int(p('qos_depth').value),
                             reliability=ReliabilityPolicy.RELIABLE)
        # outputs first, then the model, then the inputs: by the time an image publisher sees this
        # node subscribed, recorders and other consumers have had the model's loading time to
        # discover and subscribe to the outputs
        self._pub = self.create_publisher(Keypoints2D, 'keypoints', out_qos)
        self._status = self.create_publisher(TrackingStatus, 'keypoints/detector_status', out_qos)
        self._world = (self.create_publisher(Keypoints3D, 'keypoints/world', out_qos)
                       if p('publish_world').value else None)
        self.region = list(p('region').value)
        crop_box(16, 16, self.region)           # a bad region: DetectorError, the node fails to start
        self.follow = str(p('follow').value)
        if self.follow not in FOLLOW:
            raise DetectorError(f'follow {self.follow!r}: one of {", ".join(FOLLOW)}')
        self.max_people = int(p('max_people').value)
        self._roi: tuple[int, int, int, int] | None = None      # where the followed person is (pixels)
        self._finder = (make_detector(str(p('detector').value), **dict(settings, static_image_mode=True))
                        if self.follow != 'detector' else None)
        self.detector = make_detector(str(p('detector').value), **settings)   # DetectorError: node fails to start
        self.create_subscription(Image, 'image', self._on_image, image_qos)
        self.create_subscription(CameraInfo, 'camera_info', self._on_camera_info,
                                 QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1000,
                                            reliability=image_qos.reliability))
        self._camera_size: tuple[int, int] | None = None
        self._unmatched: dict[int, object] = {}    # camera_info stamps (ns) whose image has not come yet
        self._processed: deque = deque(maxlen=2000)    # recent image stamps, and as a set
        self._processed_set: set[int] = set()
        self._drop_after = float(p('drop_after_s').value)
        self._switch = float(p('switch_distance').value)
        self._last_box: np.ndarray | None = None      # x0 y0 x1 y1 of the last detection
        self.person_id = 0
        self._info_arrival: dict[int, float] = {}
        self._in_image = False
        self._image_done = None           # monotonic time the last image was answered
        self.create_timer(0.5, self._check_late)
        self._last_stamp: int | None = None
        self.counts: dict[str, int] = {}
        self.get_logger().info(f'{p("detector").value} ready '
                               f'({"static images" if self._static else "video, tracking across frames"})')

    def _on_camera_info(self, msg: CameraInfo) -> None:
        st = stamp_to_ns(msg.header.stamp)
        # a stamped camera_info whose image was not processed announces an image: it comes later,
        # or (the camera_info older than an image already processed) it never came
        if st > 0 and st not in self._processed_set and st not in self._unmatched and len(self._unmatched) < 10000:
            self._unmatched[st] = msg.header
            self._info_arrival[st] = time.monotonic()
            if self._last_stamp is not None and st < self._last_stamp:
                self._report_dropped(self._last_stamp)
        size = (int(msg.width), int(msg.height))
        if size[0] > 0 and size[1] > 0:
            if size != self._camera_size:
                self.get_logger().info(f'camera_info: keypoints on a {size[0]}x{size[1]} pixel grid')
            self._camera_size = size

    def busy(self) -> bool:
        """An image in the works or answered within ``BUSY_AFTER_IMAGE_S``, or images announced and not yet here."""
        done = self._image_done
        return (self._in_image or bool(self._unmatched)
                or (done is not None and time.monotonic() - done < BUSY_AFTER_IMAGE_S))

    def pending_frames(self) -> int:
        """Images without an answer yet: the one in the works and those camera_info announced."""
        return int(self._in_image) + len(self._unmatched)

    def _on_image(self, msg: Image) -> None:
        self._in_image = True
        try:
            self._answer_image(msg)
        finally:
            self._in_image = False
            self._image_done = time.monotonic()

    def _answer_image(self, msg: Image) -> None:
        image_size = (int(msg.width), int(msg.height))
        out_size = self._camera_size or image_size
        stamp = stamp_to_ns(msg.header.stamp)
        if not self._static and self._last_stamp is not None and stamp < self._last_stamp:
            self.get_logger().info('image stamps went back (a new sequence): tracking restarts')
            self.detector.reset()
        self._last_stamp = stamp
        if len(self._processed) == self._processed.maxlen:
            self._processed_set.discard(self._processed[0])
        self._processed.append(stamp)
        self._processed_set.add(stamp)
        self._unmatched.pop(stamp, None)
        self._info_arrival.pop(stamp, None)
        self._report_dropped(stamp)
        keypoints = None
        try:
            rgb = image_msg_to_rgb(msg)
            keypoints = self._detect(rgb)
            reason, text = ('ok', '') if keypoints is not None else ('no_person', 'no person in this image')
        except ImageError as err:
            reason, text = err.reason, str(err)
        except (DetectorError, RuntimeError, ValueError) as err:   # mediapipe raises RuntimeError / ValueError
            reason, text = 'detector_error', f'detector failed: {err}'
        switched = ''
        if keypoints is not None:
            switched = self._follow(keypoints)
            if switched:
                reason, text = 'person_switched', switched
                self.get_logger().warning(f'image {stamp} ns: {switched}', throttle_duration_sec=1.0)
        if reason not in ('ok', 'no_person', 'person_switched'):
            self.get_logger().warning(f'image {stamp} ns rejected: {reason}: {text}', throttle_duration_sec=1.0)
        self.counts[reason] = self.counts.get(reason, 0) + 1
        if self._world is not None:          # first, so that a consumer has it when the keypoints come
            world = self.detector.last_world if keypoints is not None else None
            self._world.publish(world_to_keypoints3d_msg(msg.header, world, person_id=self.person_id))
        if keypoints is not None:
            if out_size != image_size:
                keypoints = keypoints.copy()
                keypoints[:, 0] *= out_size[0] / image_size[0]
                keypoints[:, 1] *= out_size[1] / image_size[1]
            self._pub.publish(coco17_to_keypoints_msg(msg.header, keypoints, out_size, person_id=self.person_id))
        else:
            self._pub.publish(empty_keypoints_msg(msg.header, out_size))
        status = TrackingStatus()
        status.header = msg.header
        status.success = reason in ('ok', 'person_switched')
        status.tracking_error = -1.0
        status.reason = reason
        status.message = text if keypoints is None or switched else \
            f'{int(np.sum(keypoints[:, 2] >= 0.5))} of 17 keypoints at confidence >= 0.5'
        self._status.publish(status)

    def _detect(self, rgb: np.ndarray):
        """The followed person's keypoints (whole-image pixels) or None."""
        if self._finder is None:
            return detect_in_region(self.detector, rgb, self.region)
        h, w = rgb.shape[:2]
        box = crop_box(w, h, self.region) or (0, 0, w, h)
        if self._roi is None:                   # (re)acquire: look for everybody, choose one
            x0, y0, x1, y1 = box
            people = find_people(self._finder, np.ascontiguousarray(rgb[y0:y1, x0:x1]), self.max_people)
            chosen = choose_person(people, self.follow, x1 - x0, y1 - y0)
            if chosen is None:
                return None
            chosen = chosen.copy()
            chosen[:, 0] += x0
            chosen[:, 1] += y0
            self._roi = grow_box(person_box(chosen), 0.5, w, h)
            self.detector.reset()
            if len(people) > 1:
                self.get_logger().info(f'{len(people)} people in view: following the {self.follow} one')
        x0, y0, x1, y1 = self._roi
        kp = detect_in_region(self.detector, rgb, [x0 / w, y0 / h, x1 / w, y1 / h])
        person = person_box(kp) if kp is not None else None
        if person is None:
            self._roi = None                    # lost: choose again in the next image
            return None
        self._roi = grow_box(person, 0.5, w, h)
        lo = (max(self._roi[0], box[0]), max(self._roi[1], box[1]), min(self._roi[2], box[2]), min(self._roi[3], box[3]))
        self._roi = lo if lo[2] > lo[0] and lo[3] > lo[1] else None
        return kp

    def _follow(self, keypoints: np.ndarray) -> str:
        """'' for the same person as the last detection; else why it is another (person_id goes up)."""
        seen = keypoints[keypoints[:, 2] >= 0.3, :2]
        if len(seen) < 4:
            return ''
        box = np.array([*seen.min(axis=0), *seen.max(axis=0)])
        last, self._last_box = self._last_box, box
        if last is None:
            return ''
        h0, h1 = max(last[3] - last[1], 1.0), max(box[3] - box[1], 1.0)
        move = float(np.linalg.norm((box[:2] + box[2:]) / 2 - (last[:2] + last[2:]) / 2)) / max(h0, h1)
        ratio = h1 / h0
        if move <= self._switch and 0.5 <= ratio <= 2.0:
            return ''
        self.person_id += 1
        return (f'another person (person_id {self.person_id}): the detection moved {move:.2f} box heights and '
                f'its height changed x{ratio:.2f} since the last one')

    def _check_late(self) -> None:
        now = time.monotonic()
        late = [st for st, t in self._info_arrival.items() if now - t > self._drop_after]
        if late:
            self._report_dropped(max(late) + 1)

    def _report_dropped(self, stamp: int) -> None:
        """A dropped status for each camera_info older than ``stamp`` whose image never came."""
        lost = sorted(st for st in self._unmatched if st < stamp)
        if not lost:
            return
        self.get_logger().warning(f'{len(lost)} images never reached the detector (it is slower than the camera; '
                                  'raise image_qos_depth, use image_reliable, or feed slower)',
                                  throttle_duration_sec=2.0)
        for st in lost:
            header = self._unmatched.pop(st)
            self._info_arrival.pop(st, None)
            self.counts['dropped'] = self.counts.get('dropped', 0) + 1
            status = TrackingStatus()
            status.header = header
            status.success = False
            status.tracking_error = -1.0
            status.reason = 'dropped'
            status.message = 'image not received: the detector fell behind the camera'
            self._status.publish(status)

    def destroy_node(self):
        for name in ('detector', '_finder'):            # absent when the model failed to load
            detector = getattr(self, name, None)
            if detector is not None:
                detector.close()
        return super().destroy_node()


def main(args=None) -> int:
    from physguide_physics.node_runtime import run_node
    return run_node(KeypointDetectorNode, args, label='keypoint_detector: failed to start')


if __name__ == '__main__':
    raise SystemExit(main())
