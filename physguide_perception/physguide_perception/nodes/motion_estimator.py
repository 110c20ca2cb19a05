"""motion_estimator: keypoints -> physics-guided motion, as a ROS 2 node.

Subscribes ``keypoints`` (physguide_msgs/Keypoints2D, COCO-17) and ``camera_info``
(sensor_msgs/CameraInfo); runs the streaming estimator (:mod:`physguide_perception.sampling`)
with the shipped ONNX models; each guided denoising step and each commit is a call of the
``track_motion`` service of ``physics_tracker``, which publishes the committed frames
(``joint_states``, ``contacts``, ...); a commit is simulated while the estimator works on the next
frames (the tracker answers in order). Publishes ``motion/kinematic``
(physguide_msgs/HumanMotion, the denoised kinematic pose of each final frame) and
``motion/status`` (physguide_msgs/TrackingStatus): one per input frame, with reason ``ok``,
``interpolated`` (no usable detection, filled in from its neighbours), ``tracking_failed``,
``no_person``, ``no_camera_info``, ``invalid_input``, ``duplicate_stamp``, ``out_of_order``,
``tracker_unavailable`` or ``dropped``.

Every frame is accounted for: a frame that arrives while ``max_queue`` frames already wait for
the worker gets ``dropped`` at once (the message says why); keypoint messages that DDS reports
lost before they reached the node (the ``message_lost`` event) are counted and reported in a
``dropped`` status with an empty stamp; the subscription's history depth is ``queue_depth``.
When the tracker fails (not there, or no answer within ``track_timeout_s``), the frames of that
estimate get ``tracker_unavailable`` and later frames get it at once, without waiting, until the
tracker's service is back (it is probed every ``tracker_retry_s``); then tracking resumes.

The detector's own 3D keypoints (``keypoints/world``, physguide_msgs/Keypoints3D: MediaPipe's
world landmarks from ``keypoint_detector``) go into the encoder beside the 2D keypoints of the
same stamp when ``world_keypoints`` is true and the models take them (the shipped ones do), and
are blended into each final pose before tracking (``landmark_weight``: their share in each body
keypoint relative to the hips across the image, ``landmark_depth_weight`` along the optical axis,
:mod:`physguide_perception.fusion`; models without a 3D input
still get the blend); a frame waits at most ``world_wait_s`` for its 3D once that topic has been
seen, and a frame without them is estimated from 2D alone (a bag without the topic works as
before).

Keypoints are undistorted with the camera_info's distortion model (``plumb_bob``,
``rational_polynomial`` or ``equidistant``; :mod:`physguide_perception.undistort`) before they
are used, so the estimator's pinhole camera sees them where an ideal lens would have put them.

Camera pose in the world (z up, floor at z = 0): parameters ``camera_height``,
``camera_pitch_deg`` (down positive), ``camera_roll_deg`` and ``camera_yaw_deg``; the camera
stands at the world's x-y origin looking along +x turned by the yaw. A message on
``camera_pose`` (geometry_msgs/PoseStamped: the pose of the camera's optical frame, x right,
y down, z forward, in the world) replaces them from then on, for example from a calibration
or a localised robot. Extrinsics replace the four parameters: ``camera_rotation`` and
``camera_translation`` (``x_cam = R x_world + t``, as OpenCV calibrations write them).
With ``camera_from_feet`` (and no extrinsics) the height, pitch and roll are estimated from the
person's feet on the floor over the first ``camera_from_feet_s`` of input
(:mod:`physguide_perception.camera_estimate`; ``camera_height`` is the prior); the frames wait
meanwhile and the floor found is the surface the person stands on. ``motion/camera_pose``
(geometry_msgs/PoseStamped, latched) carries the camera pose in use whenever it changes.

Any frame rate: the networks and the tracker work at ``rate`` (30 Hz); input at 24, 25, 50,
60 fps or with dropped frames is resampled to it from the stamps and each input frame gets its
status and kinematic pose at its own stamp (:mod:`physguide_perception.resample`); the tracker's
outputs come at the networks' rate (every input of a 30 fps stream, every other of 60 fps).

Frames are estimated on a worker thread (callbacks only queue them), so the node works with any
executor. When no frame arrives for ``flush_after_s`` (end of a bag), pending frames are
committed.
"""

from __future__ import annotations

import queue
import sys
import threading
import time
from dataclasses import replace

import numpy as np
from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor
from rclpy.node import Node
from physguide_physics.node_runtime import CheckedParameters
from rclpy.event_handler import SubscriptionEventCallbacks
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from geometry_msgs.msg import PoseStamped
from sensor_msgs.msg import CameraInfo
from std_msgs.msg import Header
from std_srvs.srv import Trigger

from physguide_msgs.msg import HumanMotion, Keypoints2D, Keypoints3D, TrackingStatus
from physguide_msgs.srv import TrackMotion

from physguide_physics.conversions import doubles
from physguide_physics.rotations import quat_to_matrix

from ..conversions import keypoints3d_msg_to_array, keypoints_msg_to_arrays
from ..features import MIN_CONFIDENCE
from ..keypoints import CheckConfig, check_frame
from ..camera_estimate import BodyHeights, estimate_camera_from_feet
from ..motion import MotionError, camera_from_info, camera_pose_from_extrinsics, camera_pose_from_parameters
from ..runtime import DEFAULT_MODELS, MotionModels
from ..resample import ResampledEstimator, stamp_ns
from ..sampling import NETWORK_RATE_HZ, EstimatorConfig, SamplerConfig, SlidingWindowEstimator, TrackOutcome
from ..undistort import DistortionError, has_distortion, undistort_pixels


#: floor estimates (each over floor_from_feet_s of frames) tried after a person switch
FLOOR_TRIES = 4


class ServiceTracker:
    """Tracker backend over the ``track_motion`` service (called from the worker thread).

    A commit is sent with :meth:`simulate_async`: the worker goes on with the next frames while
    the tracker simulates it, and ``notify()`` (from the executor's thread) says when the answer
    is there. The tracker answers its calls in order, so a guided step sent later simulates from
    the state after the commit. A tentative commit (the fallback on) is waited for before the next
    guided step: where the tracker declined it, it goes again with its fallback first.

    After a failed call the tracker counts as down: calls fail at once (no waiting) until the
    service is there again and ``retry_s`` has passed since the last failure, when one call tries
    it again with the full timeout."""

    def __init__(self, node, qpos_names: list[str], timeout_s: float, frame_id: str, retry_s: float = 1.0,
                 notify=None):
        self.node = node
        self.names = qpos_names
        self.timeout = timeout_s
        self.retry = retry_s
        self.frame_id = frame_id
        self.notify = notify
        self.client = node.create_client(TrackMotion, 'track_motion')
        self.reset_client = node.create_client(Trigger, 'reset')
        self.down: str | None = None          # why the last call failed; None while the tracker answers
        self._failed_at = 0.0

    def _failed(self, err: TimeoutError) -> TimeoutError:
        if self.down is None:
            self.node.get_logger().error(f'tracker down: {err}; frames get tracker_unavailable at once '
                                         f'until it is back')
        self.down, self._failed_at = str(err), time.monotonic()
        return err

    def _send(self, client, req, notify=None):
        """Send a request (the tracker must be up); returns (future, answered event)."""
        if self.down is not None:
            if not client.service_is_ready():
                raise TimeoutError(f'{self.down} (service {client.srv_name} still not available)')
            if time.monotonic() - self._failed_at < self.retry:
                raise TimeoutError(f'{self.down} (retrying every {self.retry:g} s)')
        if not client.wait_for_service(timeout_sec=self.timeout if self.down is None else 0.0):
            raise self._failed(TimeoutError(f'service {client.srv_name} is not available'))
        done = threading.Event()
        fut = client.call_async(req)

        def answered(_f):
            done.set()
            if notify is not None:
                notify()
        fut.add_done_callback(answered)
        return fut, done

    def _wait(self, client, fut, done):
        """The answer to a request sent with _send, waiting at most the timeout from now."""
        if not done.wait(self.timeout):
            client.remove_pending_request(fut)
            raise self._failed(TimeoutError(f'service {client.srv_name} did not answer within {self.timeout:.1f} s'))
        if self.down is not None:
            self.node.get_logger().info('tracker back: tracking resumes')
            self.down = None
        return fut.result()

    def _call(self, client, req):
        return self._wait(client, *self._send(client, req))

    def _request(self, qpos: np.ndarray, commit: int, stamps: list, frames: int | None, fallback=None,
                 tentative: bool = False):
        req = TrackMotion.Request()
        req.frame_stamps = list(stamps)
        req.qpos_names = self.names
        req.reference_qpos = doubles(qpos)
        req.commit_frames = int(commit)
        req.simulate_frames = int(frames or 0)
        req.frame_id = self.frame_id
        req.motion_only = not commit          # a guided step needs the motion alone
        req.tentative = bool(tentative)
        if fallback is not None:
            req.fallback_qpos = doubles(fallback)
        return req

    @staticmethod
    def _outcome(resp, n: int) -> TrackOutcome:
        if not resp.accepted:
            raise RuntimeError(f'track_motion rejected the window: {resp.message}')
        return TrackOutcome(np.asarray(resp.tracked_qpos).reshape(n, -1), np.asarray(resp.success, bool),
                            list(resp.contacts), fallback=bool(resp.fallback), committed=bool(resp.committed))

    def simulate(self, qpos: np.ndarray, commit: int, stamps: list, frames: int | None = None,
                 fallback: np.ndarray | None = None, tentative: bool = False) -> TrackOutcome:
        resp = self._call(self.client, self._request(qpos, commit, stamps, frames, fallback, tentative))
        return self._outcome(resp, int(frames or len(stamps)))

    def simulate_async(self, qpos: np.ndarray, commit: int, stamps: list, frames: int | None = None,
                       fallback: np.ndarray | None = None, tentative: bool = False):
        # a commit's answer wakes the worker (a guided step's is waited for)
        fut, done = self._send(self.client, self._request(qpos, commit, stamps, frames, fallback, tentative),
                               self.notify if commit else None)
        return _ServiceCall(self, fut, done, int(frames or len(stamps)))

    def reset(self) -> None:
        try:
            self._call(self.reset_client, Trigger.Request())
        except TimeoutError as err:
            self.node.get_logger().warning(f'tracker reset failed: {err}')


class MotionEstimatorNode(CheckedParameters, Node):

    def __init__(self, *, node_name: str = 'motion_estimator', **kwargs):
        super().__init__(node_name, **kwargs)
        d = self.declare_parameter
        ro = dict(read_only=True)
        e, s = EstimatorConfig(), SamplerConfig()
        d('models', '', ParameterDescriptor(description='folder with model.json and the ONNX files; empty: '
                                                        'the models shipped in physguide_perception', **ro))
        d('body', '', ParameterDescriptor(description='body JSON (bodies/<id>.json of physguide data build); '
                                                      'empty: a standard body of `height`. Must match the '
                                                      'tracker\'s', **ro))
        d('height', 1.75, ParameterDescriptor(description='standing height (m) of the standard body',
                                             floating_point_range=[FloatingPointRange(from_value=0.5, to_value=2.6)],
                                             **ro))
        d('window', e.window, ParameterDescriptor(description='frames per estimate (H)',
                                                  integer_range=[IntegerRange(from_value=2, to_value=256)], **ro))
        d('stride', e.stride, ParameterDescriptor(description='new frames between estimates',
                                                  integer_range=[IntegerRange(from_value=1, to_value=256)], **ro))
        d('lookahead', e.lookahead, ParameterDescriptor(description='newest frames kept uncommitted',
                                                        integer_range=[IntegerRange(from_value=0, to_value=256)], **ro))
        d('min_frames', e.min_frames, ParameterDescriptor(description='frames a new track needs before its first '
                                                                  'estimate (fewer frames than the window; at most window)', **ro))
        d('min_keypoints', e.min_keypoints,
          ParameterDescriptor(description='keypoints (of 17, above the confidence floor) a detection needs to '
                                          'count; fewer is treated as a missing detection (filled in, status '
                                          'interpolated; the track ends after max_gap such frames)',
                              integer_range=[IntegerRange(from_value=1, to_value=17)], **ro))
        d('steps', s.steps, ParameterDescriptor(description='reverse diffusion steps T (0: encoder sample)',
                                                integer_range=[IntegerRange(from_value=0, to_value=50)], **ro))
        d('guided', s.guided, ParameterDescriptor(description='physics-guided steps s (the last s of T)',
                                                  integer_range=[IntegerRange(from_value=0, to_value=50)], **ro))
        d('gradient', s.gradient, ParameterDescriptor(description='reprojection gradient in the condition', **ro))
        d('start', s.start, ParameterDescriptor(
            description='where on the noise schedule the reverse chain starts: 1 from pure noise of the encoder\'s '
                        'Gaussians; below 1 from the encoder\'s estimate noised to that level (the chain refines it)',
            floating_point_range=[FloatingPointRange(from_value=0.01, to_value=1.0)], **ro))
        d('mirror', s.mirror, ParameterDescriptor(
            description='also run the networks on each window\'s mirror image (left and right swapped) and average '
                        'the two answers: all (the encoder\'s Gaussians and the denoiser\'s predictions), encoder '
                        'or none',
            **ro))
        d('physics', e.physics, ParameterDescriptor(description='commit through the tracker (false: kinematic '
                                                                'output only, no joint_states)', **ro))
        d('fallback', e.fallback, ParameterDescriptor(
            description='the encoder mean\'s window as each commit\'s fallback: a commit goes to the tracker '
                        'tentatively; where a committed frame of the denoised window fails, it goes again with the '
                        'mean\'s window, which the tracker commits if it tracks every one (steps > 0 with physics '
                        'only)', **ro))
        d('max_gap', e.max_gap, ParameterDescriptor(description='frames without a detection before the '
                                                                'person counts as gone', **ro))
        d('seed', 0, ParameterDescriptor(description='seed of the encoder sampling', **ro))
        d('smooth', e.smooth, ParameterDescriptor(description='Gaussian smoothing (frames) of the joint angles and '
                                                              'orientation of each final kinematic window, across '
                                                              'the frames already committed, before tracking; 0: off', **ro))
        d('smooth_root', float(e.smooth_root), ParameterDescriptor(description='the same for the root position '
                                                                             '(frames); 0: off', **ro))
        d('camera_height', 1.5, ParameterDescriptor(description='camera height above the floor (m)', **ro))
        d('camera_pitch_deg', 0.0, ParameterDescriptor(description='camera pitch, down positive (deg)', **ro))
        d('camera_roll_deg', 0.0, ParameterDescriptor(description='camera roll (deg)', **ro))
        d('camera_yaw_deg', 0.0, ParameterDescriptor(description='camera yaw about world z (deg)', **ro))
        d('camera_rotation', [0.0], ParameterDescriptor(
            description='extrinsics instead of the height, pitch, roll and yaw: the world -> camera rotation R '
                        'of x_cam = R x_world + t (OpenCV convention, world z up, floor at z = 0) as a Rodrigues '
                        'vector (3 values), a quaternion w x y z (4) or a row-major matrix (9); [0.0]: not given',
            **ro))
        d('camera_translation', [0.0], ParameterDescriptor(description='t of the extrinsics (3 values, m)', **ro))
        d('camera_from_feet', False, ParameterDescriptor(
            description='estimate the camera height, pitch and roll from the person\'s feet on the floor over the '
                        'first camera_from_feet_s of input (the frames wait meanwhile) instead of the camera_* '
                        'parameters; the floor found is the surface the person stands on', **ro))
        d('camera_from_feet_s', 2.0, ParameterDescriptor(description='seconds of input (by stamp) the camera '
                                                                     'estimate uses', **ro))
        d('rate', NETWORK_RATE_HZ, ParameterDescriptor(
            description='the networks\' frame rate (Hz; the data set\'s): input at any rate is resampled to it '
                        'from the stamps, results come back at the input stamps. Keep physics_tracker.fps equal',
            floating_point_range=[FloatingPointRange(from_value=1.0, to_value=1000.0)], **ro))
        d('floor_from_feet_s', 0.5, ParameterDescriptor(
            description='with camera_from_feet: when another person is followed (person_id changes) the track '
                        'restarts and the height of the surface under the new person\'s feet is estimated over '
                        'this long (pitch and roll kept); 0: keep the floor', **ro))
        d('frame_id', 'world', ParameterDescriptor(description='world frame of the outputs', **ro))
        d('track_timeout_s', 5.0, ParameterDescriptor(description='wait for track_motion at most this long', **ro))
        d('flush_after_s', 0.5, ParameterDescriptor(description='commit pending frames after this long '
                                                                'without input (end of a stream)', **ro))
        d('tracker_retry_s', 1.0, ParameterDescriptor(description='while the tracker is down, probe it again '
                                                                  'after this long (frames in between get '
                                                                  'tracker_unavailable at once)', **ro))
        d('reliable', True, ParameterDescriptor(description='reliable QoS on keypoints', **ro))
        d('queue_depth', 1000, ParameterDescriptor(description='history depth of the keypoints subscription '
                                                               '(messages DDS keeps for the node)',
                                                   integer_range=[IntegerRange(from_value=1, to_value=100000)], **ro))
        d('max_queue', 1000, ParameterDescriptor(description='keypoint frames waiting for the worker at most; '
                                                             'a frame beyond gets status dropped at once',
                                                 integer_range=[IntegerRange(from_value=1, to_value=100000)], **ro))
        d('world_keypoints', True, ParameterDescriptor(
            description='use the detector\'s 3D keypoints (keypoints/world) when they come: in the encoder '
                        '(models with a 3D input) and blended into the pose (landmark_weight)', **ro))
        d('landmark_weight', e.fusion.weight, ParameterDescriptor(
            description='share of the detector\'s 3D keypoints in each body keypoint of the final pose (relative '
                        'to the hips, across the image; the pose is moved there before tracking); 0: only the '
                        'encoder sees them',
            floating_point_range=[FloatingPointRange(from_value=0.0, to_value=1.0)], **ro))
        d('landmark_depth_weight', e.fusion.depth_weight, ParameterDescriptor(
            description='the same share along the camera\'s optical axis (depth), where the detector\'s 3D is '
                        'off most',
            floating_point_range=[FloatingPointRange(from_value=0.0, to_value=1.0)], **ro))
        d('landmark_orientation', e.fusion.orientation, ParameterDescriptor(
            description='the body\'s orientation in the blend: blend (the detector\'s, solved with the '
                        'articulation), ours (its 3D rotated onto the estimate first: the articulation alone is '
                        'blended) or apart (as ours, then the body turned by landmark_weight of the rotation '
                        'between the two)', **ro))
        d('ground_reference', e.ground, ParameterDescriptor(
            description='move each window\'s kinematic poses up or down onto the floor (z = 0) before they are '
                        'tracked, so that the character can follow them: a single camera\'s depth error '
                        'makes an estimate float or sink', **ro))
        d('ground_quantile', e.ground_quantile, ParameterDescriptor(
            description='the floor level of a window for ground_reference: this quantile of its frames\' '
                        'lowest points (0: the lowest frame)',
            floating_point_range=[FloatingPointRange(from_value=0.0, to_value=1.0)], **ro))
        d('level_feet', e.level_feet, ParameterDescriptor(
            description='turn the standing feet of each final window (sole near the floor, ankle slow) this '
                        'share of the way toward a level sole before tracking (0: off): COCO-17 has no heel '
                        'or toe, and the guessed feet stand toes-down',
            floating_point_range=[FloatingPointRange(from_value=0.0, to_value=1.0)], **ro))
        d('ground_band', e.ground_band, ParameterDescriptor(
            description='then put each final frame whose lowest point is within this height (m) of the floor '
                        'onto it, the frames above it (in the air) moved as their neighbours on the floor '
                        '(0: off): a window on the floor still has frames that float and sink about it',
            floating_point_range=[FloatingPointRange(from_value=0.0, to_value=1.0)], **ro))
        d('root_from_keypoints', e.root_fit, ParameterDescriptor(
            description='move each final pose across the floor (its height kept) to where it projects best onto '
                        'its detections, before smoothing and tracking', **ro))
        d('world_wait_s', 0.1, ParameterDescriptor(
            description='once keypoints/world has been seen, a frame waits this long for its 3D keypoints '
                        '(then it is estimated from 2D alone)', **ro))
        d('camera_wait_s', 2.0, ParameterDescriptor(description='frames wait this long for the first '
                                                                'camera_info, then get status no_camera_info', **ro))
        gp = lambda n: self.get_parameter(n).value  # noqa: E731
        from physguide_physics.humanoid import build_humanoid
        from physguide_physics.body import load_body
        self.humanoid = build_humanoid(load_body(gp('body'), float(gp('height')), 0.0))
        import mujoco  # noqa: F401 - loaded at start (0.2 s here), not while the first frames wait for their estimate
        self.models = MotionModels(gp('models') or DEFAULT_MODELS)
        self.cfg = EstimatorConfig(window=int(gp('window')), stride=int(gp('stride')),
                                   lookahead=int(gp('lookahead')), physics=bool(gp('physics')),
                                   fallback=bool(gp('fallback')),
                                   max_gap=int(gp('max_gap')), smooth=float(gp('smooth')),
                                   smooth_root=float(gp('smooth_root')),
                                   min_frames=int(gp('min_frames')), min_keypoints=int(gp('min_keypoints')),
                                   fusion=replace(e.fusion, weight=float(gp('landmark_weight')),
                                                  depth_weight=float(gp('landmark_depth_weight')),
                                                  orientation=str(gp('landmark_orientation'))),
                                   root_fit=bool(gp('root_from_keypoints')),
                                   ground=bool(gp('ground_reference')),
                                   ground_quantile=float(gp('ground_quantile')),
                                   level_feet=float(gp('level_feet')),
                                   ground_band=float(gp('ground_band')),
                                   sampler=SamplerConfig(int(gp('steps')), int(gp('guided')), bool(gp('gradient')),
                                                         start=float(gp('start')), mirror=str(gp('mirror'))))
        self.cfg.validate()
        if self.cfg.sampler.guided > self.cfg.sampler.steps:
            raise ValueError(f'guided ({self.cfg.sampler.guided}) must not exceed steps ({self.cfg.sampler.steps})')
        self.rotation, self.position = camera_pose_from_parameters(
            float(gp('camera_height')), float(gp('camera_pitch_deg')), float(gp('camera_roll_deg')),
            float(gp('camera_yaw_deg')))
        self.camera_source = 'parameters'
        extrinsics = camera_pose_from_extrinsics(list(gp('camera_rotation')), list(gp('camera_translation')))
        if extrinsics is not None:
            self.rotation, self.position = extrinsics
            self.camera_source = 'extrinsics'
        self.camera_prior_height = float(gp('camera_height'))
        # estimate the camera from the feet unless extrinsics fix it (a camera_pose message also stops it)
        self._feet_pending = bool(gp('camera_from_feet')) and extrinsics is None
        self.feet_span = float(gp('camera_from_feet_s'))
        self.floor_span = float(gp('floor_from_feet_s'))
        self._feet_estimate = None           # the CameraEstimate in use (camera_source 'feet')
        self._person: int | None = None      # person_id of the track
        self._floor_frames: list = []        # (msg, verdict) held while the new floor is estimated
        self._floor_pending = False
        self._floor_tries = 0                # failed floor estimates since the last person switch
        self._camera_from = None             # stamp of the first frame the next camera pose applies to
        self.frame_id = gp('frame_id')
        self.flush_after = float(gp('flush_after_s'))
        # a commit's answer wakes the worker, which hands its frames out (the worker goes on meanwhile)
        self.backend = ServiceTracker(self, self.humanoid.qpos_names(), float(gp('track_timeout_s')),
                                      self.frame_id, float(gp('tracker_retry_s')),
                                      notify=lambda: self._queue.put(('poll', None))) if self.cfg.physics else None
        self.seed = int(gp('seed'))
        self.rate = float(gp('rate'))
        self.estimator = None
        self._camera_info = None
        self._waiting: list = []
        self.camera_wait = float(gp('camera_wait_s'))
        self._last_stamp = None
        self._last_input = None
        self._queue: queue.Queue = queue.Queue()
        self._input_notes: dict[int, str] = {}
        self.counts: dict[str, int] = {}
        self.max_queue = int(gp('max_queue'))
        self._queued_frames = 0               # keypoint frames in the queue (callbacks add, the worker takes)
        self._count_lock = threading.Lock()
        qos = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=int(gp('queue_depth')),
                         reliability=ReliabilityPolicy.RELIABLE if gp('reliable') else ReliabilityPolicy.BEST_EFFORT)
        self.create_subscription(Keypoints2D, 'keypoints', self._on_keypoints_msg, qos,
                                 event_callbacks=SubscriptionEventCallbacks(message_lost=self._on_lost))
        self.create_subscription(CameraInfo, 'camera_info', self._on_camera_info, 10)
        self._world: dict[int, np.ndarray | None] = {}     # stamp (ns) -> the detector's 3D keypoints
        self._world_seen = None                            # monotonic time of the last keypoints/world
        self._world_cv = threading.Condition()
        self.world_wait = float(gp('world_wait_s'))
        self.world_used = 0                                # frames estimated with 3D keypoints
        if gp('world_keypoints') and (self.models.landmark_dim or self.cfg.fusion.weight > 0):
            self.create_subscription(Keypoints3D, 'keypoints/world', self._on_world, qos)
        self.create_subscription(PoseStamped, 'camera_pose', self._on_camera_pose, 10)
        self._kinematic = self.create_publisher(HumanMotion, 'motion/kinematic', 100)
        self._status = self.create_publisher(TrackingStatus, 'motion/status', 100)
        latched = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                             durability=DurabilityPolicy.TRANSIENT_LOCAL)
        self._camera_pub = self.create_publisher(PoseStamped, 'motion/camera_pose', latched)
        self.create_service(Trigger, 'reset_estimator', self._on_reset)
        self._stop = threading.Event()
        self._flushing = threading.Event()   # set while the worker commits the tail after a pause
        self._worker = threading.Thread(target=self._run, name='motion_estimator', daemon=True)
        self._worker.start()
        self.get_logger().info(
            f'window {self.cfg.window}, stride {self.cfg.stride}, lookahead {self.cfg.lookahead}, '
            f'T={self.cfg.sampler.steps}, s={self.cfg.sampler.guided}, physics {"on" if self.cfg.physics else "off"}')
        if self.cfg.window != self.models.window:
            self.get_logger().warning(
                f'window {self.cfg.window} differs from the {self.models.window} frames the networks were trained '
                f'on (model.json): the estimate is usually worse; set window:={self.models.window}')

    # -- callbacks (ROS executor threads) ---------------------------------------------------------
    def _on_keypoints_msg(self, msg: Keypoints2D) -> None:
        with self._count_lock:
            full = self._queued_frames >= self.max_queue
            if not full:
                self._queued_frames += 1
        if full:
            self.get_logger().warning(f'{self.max_queue} frames already wait for the estimator: frames are dropped '
                                      '(raise max_queue, or feed slower)', throttle_duration_sec=2.0)
            self._publish_status(msg.header, False, 'dropped',
                                 f'queue_overflow: {self.max_queue} frames were waiting for the estimator')
            return
        self._queue.put(('kp', msg))

    def _on_world(self, msg: Keypoints3D) -> None:
        stamp = stamp_ns(msg.header.stamp)
        arr = keypoints3d_msg_to_array(msg) if msg.layout in ('coco17', '') else None
        if arr is None and msg.person_id >= 0:
            self.get_logger().warning(f'keypoints/world at {stamp} ns: layout {msg.layout!r} with '
                                      f'{len(msg.x)} points, expected coco17 with 17: not used',
                                      throttle_duration_sec=2.0)
        with self._world_cv:
            self._world[stamp] = arr
            self._world_seen = time.monotonic()
            while len(self._world) > 3000:          # about 100 s at 30 fps: frames never asked for
                self._world.pop(next(iter(self._world)))
            self._world_cv.notify_all()

    def _world_for(self, stamp: int, person_id: int) -> np.ndarray | None:
        """The detector's 3D keypoints of the frame at ``stamp`` (waiting up to ``world_wait_s`` when
        the topic is live), or None."""
        with self._world_cv:
            if self._world_seen is None:
                return None
            deadline = time.monotonic() + self.world_wait
            while stamp not in self._world and time.monotonic() - self._world_seen < 2.0:
                left = deadline - time.monotonic()
                if left <= 0:
                    break
                self._world_cv.wait(left)
            arr = self._world.pop(stamp, None)
        if arr is None or person_id < 0:
            return None
        self.world_used += 1
        return arr

    def _on_lost(self, info) -> None:
        n = int(info.total_count_change)
        self.get_logger().error(f'{n} keypoint messages lost before they reached the node ({info.total_count} in all; '
                                'raise queue_depth or use reliable QoS)')
        self._publish_status(Header(frame_id=self.frame_id), False, 'dropped',
                             f'lost_messages: {n} keypoint messages lost in transport ({info.total_count} in all)')

    def _on_camera_info(self, msg: CameraInfo) -> None:
        info = {'k': list(msg.k), 'width': msg.width, 'height': msg.height, 'd': list(msg.d),
                'distortion_model': msg.distortion_model}
        self._queue.put(('camera', info))

    def _on_camera_pose(self, msg: PoseStamped) -> None:
        p, q = msg.pose.position, msg.pose.orientation
        quat = np.array([q.w, q.x, q.y, q.z], dtype=np.float64)
        if not (np.isfinite(quat).all() and np.isfinite([p.x, p.y, p.z]).all()) or np.linalg.norm(quat) < 1e-6:
            self.get_logger().error('camera_pose ignored: not a finite pose', throttle_duration_sec=2.0)
            return
        self._queue.put(('pose', (quat_to_matrix(quat).T, np.array([p.x, p.y, p.z]))))

    def _on_reset(self, _req, resp):
        self._queue.put(('reset', None))
        resp.success, resp.message = True, 'estimator reset queued'
        return resp

    def busy(self) -> bool:
        """Input queued, frames waiting for camera_info, or frames not yet final."""
        # unfinished_tasks counts queued items until the worker has published their outputs, so a
        # graph that drains on busy() cannot stop between a commit and its messages
        return (self._queue.unfinished_tasks > 0 or self._flushing.is_set() or bool(self._waiting)
                or bool(self._floor_frames)
                or (self.estimator is not None and self.estimator.pending > 0))

    def pending_frames(self) -> int:
        """Input frames without a status yet: queued, waiting for camera_info, or not yet final."""
        return (self._queued_frames + len(self._waiting) + len(self._floor_frames)
                + (self.estimator.pending if self.estimator is not None else 0))

    def destroy_node(self):
        if not hasattr(self, '_stop'):           # __init__ refused its parameters before the worker existed
            return super().destroy_node()
        self._stop.set()
        self._queue.put(('stop', None))
        if self._world_seen is not None:
            print(f'[motion_estimator] {self.world_used} frames estimated with the detector\'s 3D keypoints '
                  '(keypoints/world)', file=sys.stderr, flush=True)
        if self.estimator is not None and self.cfg.fallback and self.cfg.physics and self.cfg.sampler.steps > 0:
            print(f'[motion_estimator] {self.estimator.estimator.fallbacks} frames committed from the encoder '
                  'mean\'s window (fallback: the denoised one failed there)', file=sys.stderr, flush=True)
        return super().destroy_node()

    # -- worker ------------------------------------------------------------------------------------
    def _run(self) -> None:
        while not self._stop.is_set():
            try:
                kind, item = self._queue.get(timeout=0.05)
            except queue.Empty:
                if (self._feet_pending and self._waiting and self._camera_info is not None
                        and time.monotonic() - self._last_input > self.flush_after):
                    self._camera_from_feet()             # the input paused: estimate from what came
                if (self._floor_frames and self._last_input is not None
                        and time.monotonic() - self._last_input > self.flush_after):
                    self._guarded(self._floor_from_feet)
                while (self._camera_info is None and self._waiting
                       and time.monotonic() - self._waiting[0][0] > self.camera_wait):
                    _, old, _ = self._waiting.pop(0)
                    self._publish_status(old.header, False, 'no_camera_info',
                                         f'no camera_info within {self.camera_wait:.1f} s')
                if (self.estimator is not None and self.estimator.pending and self._last_input is not None
                        and time.monotonic() - self._last_input > self.flush_after):
                    self._flushing.set()
                    try:
                        self._guarded(lambda: self._emit(self.estimator.flush()))
                    finally:
                        self._flushing.clear()
                continue
            try:
                self._handle(kind, item)
            finally:
                self._queue.task_done()
            if kind == 'stop':
                return

    def _handle(self, kind: str, item) -> None:
        if kind == 'poll':                   # a commit simulated meanwhile: its frames out
            if self.estimator is not None:
                self._guarded(lambda: self._emit(self.estimator.poll()))
        elif kind == 'camera':
            self._camera_info = item
            self._set_camera(item)
        elif kind == 'pose':
            self.rotation, self.position = item
            self.camera_source = 'camera_pose topic'
            if self._feet_pending:
                self.get_logger().info('camera_pose received: the camera is not estimated from the feet')
                self._feet_pending = False
            if self._camera_info is not None:
                self._set_camera(self._camera_info)
        elif kind == 'reset':
            self._guarded(lambda: self._emit(self.estimator.flush()) if self.estimator else None)
            if self.estimator is not None:
                self.estimator.reset()
        elif kind == 'kp':
            with self._count_lock:
                self._queued_frames -= 1
            self._last_input = time.monotonic()
            self._guarded(lambda: self._on_keypoints(item), item.header)

    def _guarded(self, fn, header=None) -> None:
        try:
            fn()
        except (TimeoutError, RuntimeError) as err:
            self.get_logger().error(f'tracker unavailable: {err}', throttle_duration_sec=2.0)
            stamps = self.estimator.abandon() if self.estimator is not None else []
            for st in stamps:
                self._publish_status(Header(stamp=st, frame_id=self.frame_id), False, 'tracker_unavailable', str(err))
            if header is not None and not any(st == header.stamp for st in stamps):
                self._publish_status(header, False, 'tracker_unavailable', str(err))

    def _set_camera(self, info: dict) -> None:
        try:
            camera = camera_from_info(info, self.rotation, self.position)
        except MotionError as err:
            self.get_logger().error(f'camera_info ignored: {err}', throttle_duration_sec=2.0)
            return
        if self.estimator is None and self._feet_pending:
            self._maybe_camera_from_feet()       # the frames wait until the estimate is made
            return
        first = self._camera_from
        self._camera_from = None
        if first is None and self._waiting:
            first = self._waiting[0][1].header.stamp
        self._publish_camera(camera, first)
        if self.estimator is None:
            inner = SlidingWindowEstimator(self.models, self.humanoid, camera, self.cfg, self.backend, seed=self.seed)
            self.estimator = ResampledEstimator(inner, rate=self.rate, make_stamp=_time_of)
            waiting, self._waiting = self._waiting, []
            for _, msg, verdict in waiting:
                self._guarded(lambda: self._push(msg, verdict), msg.header)
        else:
            self.estimator.set_camera(camera)

    def _publish_camera(self, camera, stamp=None) -> None:
        """motion/camera_pose: the camera pose in use (latched), whenever it changes, stamped with the
        first input frame it applies to (``stamp``; default the newest input)."""
        from physguide_physics.rotations import matrix_to_quat
        key = (tuple(np.round(np.asarray(camera.rotation).ravel(), 9)), tuple(np.round(camera.position, 9)))
        if key == getattr(self, '_camera_key', None):
            return
        self._camera_key = key
        msg = PoseStamped()
        msg.header.frame_id = self.frame_id
        if stamp is None:
            stamp = _time_of(self._last_stamp) if self._last_stamp is not None else self.get_clock().now().to_msg()
        msg.header.stamp = stamp
        p, q = camera.position, matrix_to_quat(np.asarray(camera.rotation).T)
        msg.pose.position.x, msg.pose.position.y, msg.pose.position.z = (float(v) for v in p)
        msg.pose.orientation.w, msg.pose.orientation.x, msg.pose.orientation.y, msg.pose.orientation.z = \
            (float(v) for v in q)
        self._camera_pub.publish(msg)

    def _maybe_camera_from_feet(self) -> None:
        """Estimate once the waiting frames span camera_from_feet_s (and camera_info is known)."""
        if not (self._feet_pending and self._camera_info is not None and self._waiting):
            return
        stamp = lambda m: m.header.stamp.sec + 1e-9 * m.header.stamp.nanosec  # noqa: E731
        if stamp(self._waiting[-1][1]) - stamp(self._waiting[0][1]) >= self.feet_span:
            self._camera_from_feet()

    def _feet_input(self, verdicts) -> tuple[np.ndarray, np.ndarray]:
        """(N, 17, 3) undistorted keypoints of the usable frames among ``verdicts``, and K (3x3)."""
        kps = []
        for verdict in verdicts:
            if verdict.ok:
                kp = np.array(verdict.keypoints, dtype=np.float64)
                kp[:, 0], kp[:, 1] = self._undistort(kp[:, 0], kp[:, 1])
                kps.append(kp)
        return (np.array(kps).reshape(-1, 17, 3),
                np.asarray(self._camera_info['k'], dtype=np.float64).reshape(3, 3))

    def _camera_from_feet(self) -> None:
        info = self._camera_info
        kps, k = self._feet_input(verdict for _, _, verdict in self._waiting)
        est = estimate_camera_from_feet(kps, k[0, 0], k[1, 1], k[0, 2], k[1, 2],
                                        BodyHeights.of_humanoid(self.humanoid),
                                        prior_height=self.camera_prior_height)
        self._feet_pending = False
        if est.ok:
            self.rotation, self.position = camera_pose_from_parameters(est.height, est.pitch_deg, est.roll_deg, 0.0)
            self.camera_source = 'feet'
            self._feet_estimate = est
            self.get_logger().info(f'camera from the feet over {len(self._waiting)} frames: {est.describe()}')
        else:
            self.get_logger().warning(f'camera not estimated from the feet ({est.message}); using the camera_* '
                                      'parameters')
        self._set_camera(info)

    def _undistort(self, x: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        info = self._camera_info
        if info is None or not has_distortion(info.get('d')) or len(x) != len(y):
            return x, y
        try:
            uv = undistort_pixels(np.stack([x, y], -1), info['k'], info['d'], info.get('distortion_model') or 'plumb_bob')
        except DistortionError as err:
            self.get_logger().error(f'keypoints used as they are: {err}', throttle_duration_sec=5.0)
            return x, y
        return uv[:, 0], uv[:, 1]

    def _floor_from_feet(self) -> None:
        """The surface under the new person's feet (pitch and roll kept), then the held frames."""
        from ..camera_estimate import estimate_height_from_feet
        held, self._floor_frames = self._floor_frames, []
        self._floor_pending = False
        kps, k = self._feet_input(verdict for _, verdict in held)
        old = self._feet_estimate
        est = estimate_height_from_feet(kps, k[0, 0], k[1, 1], k[0, 2], k[1, 2],
                                        BodyHeights.of_humanoid(self.humanoid), old.pitch_deg, old.roll_deg)
        if est.ok:
            self.get_logger().info(f'support surface under the new person: {self.position[2] - est.height:+.2f} m '
                                   f'from the last one (camera {est.height:.2f} m above it, {est.frames} frames)')
            if self._floor_tries:                # frames went on with the old floor meanwhile: a new track
                self._emit(self.estimator.flush())
                self.estimator.reset()
            self.rotation, self.position = camera_pose_from_parameters(est.height, old.pitch_deg, old.roll_deg, 0.0)
            self._camera_from = held[0][0].header.stamp
            self._set_camera(self._camera_info)
            self._floor_tries = 0
        else:
            self._floor_tries += 1
            retry = self._floor_tries < FLOOR_TRIES
            self.get_logger().warning(f'support surface not estimated ({est.message}); '
                                      + ('trying again on the next frames' if retry else 'the floor stays'))
            if not retry:
                self._floor_tries = 0
        for msg, verdict in held:
            self._guarded(lambda: self._push(msg, verdict, held=True), msg.header)
        if self._floor_tries:                    # not found yet: the next frames try again
            self._floor_pending = True

    def _new_person(self, msg: Keypoints2D, stamp: int) -> None:
        """The detector follows another person: commit the old track, start a new one."""
        self.get_logger().warning(f'person_id {self._person} -> {msg.person_id}: another person, the track restarts')
        self._emit(self.estimator.flush())
        self.estimator.reset()
        self._input_notes[stamp] = f'another person (person_id {msg.person_id}): the track restarts'
        if self.camera_source == 'feet' and self.floor_span > 0 and self._feet_estimate is not None:
            self._floor_pending = True

    def _on_keypoints(self, msg: Keypoints2D) -> None:
        x, y, c, size, stamp = keypoints_msg_to_arrays(msg)
        # the estimator's own thresholds: a frame it would not use is reported as such here
        verdict = check_frame(msg.layout, x, y, c, size, stamp, self._last_stamp,
                              CheckConfig(min_keypoints=self.cfg.min_keypoints, min_confidence=MIN_CONFIDENCE))
        if verdict.reason in ('duplicate_stamp', 'out_of_order'):
            self._publish_status(msg.header, False, verdict.reason, verdict.message)
            return
        self._last_stamp = stamp
        if self.estimator is None:
            # wait a little for camera_info (it may arrive just after the first frames), and for the
            # camera estimate from the feet when one is asked for
            self._waiting.append((time.monotonic(), msg, verdict))
            while (self._camera_info is None and self._waiting
                   and time.monotonic() - self._waiting[0][0] > self.camera_wait):
                _, old, _ = self._waiting.pop(0)
                self._publish_status(old.header, False, 'no_camera_info',
                                     f'no camera_info within {self.camera_wait:.1f} s')
            self._maybe_camera_from_feet()
            return
        self._push(msg, verdict)

    def _push(self, msg: Keypoints2D, verdict, held: bool = False) -> None:
        stamp = stamp_ns(msg.header.stamp)
        if not held:                 # a frame as it arrives (not one released after the floor estimate)
            if msg.person_id >= 0 and verdict.ok and not self._floor_pending:
                if self._person is not None and msg.person_id != self._person:
                    self._guarded(lambda: self._new_person(msg, stamp), msg.header)
                self._person = msg.person_id
            if self._floor_pending:
                self._floor_frames.append((msg, verdict))
                first = self._floor_frames[0][0].header.stamp
                if stamp - stamp_ns(first) >= self.floor_span * 1e9:
                    self._floor_from_feet()
                return
        if verdict.ok:
            kp = np.array(verdict.keypoints, dtype=np.float64)
            kp[:, 0], kp[:, 1] = self._undistort(kp[:, 0], kp[:, 1])       # camera_info is known here
        else:
            # no usable detection: the frame keeps its place in time and is filled in from its
            # neighbours; its status says why
            kp = np.full((17, 3), np.nan)
            self._input_notes[stamp] = f'{verdict.reason}: {verdict.message}'
            if verdict.reason != 'no_person':
                self.get_logger().warning(f'frame {stamp} ns: {verdict.reason}: {verdict.message}',
                                          throttle_duration_sec=1.0)
        world = self._world_for(stamp, msg.person_id) if verdict.ok else None
        self._emit(self.estimator.push(stamp, kp, msg.header.stamp, world))

    def _emit(self, frames) -> None:
        for fr in frames:
            header = Header(stamp=fr.stamp, frame_id=self.frame_id)
            if fr.kinematic is not None:
                self._kinematic.publish(self._motion_msg(header, fr.kinematic))
            note = self._input_notes.pop(stamp_ns(fr.stamp), '')
            self._publish_status(header, fr.success, fr.status, f'input {note}' if note else '')

    def _publish_status(self, header, ok: bool, reason: str, message: str) -> None:
        with self._count_lock:                # callbacks (dropped) and the worker publish
            self.counts[reason] = self.counts.get(reason, 0) + 1
        st = TrackingStatus()
        st.header = header
        st.success = bool(ok)
        st.tracking_error = -1.0
        st.reason = reason
        st.message = message
        self._status.publish(st)

    def _motion_msg(self, header, qpos) -> HumanMotion:
        from geometry_msgs.msg import Point
        from physguide_physics.skeleton import JOINTS
        joints, _ = self.estimator.kinematics(np.asarray(qpos)[None])
        msg = HumanMotion()
        msg.header = header
        msg.joint_names = list(JOINTS)
        msg.positions = [Point(x=float(p[0]), y=float(p[1]), z=float(p[2])) for p in joints[0]]
        p = msg.root_pose
        p.position.x, p.position.y, p.position.z = (float(v) for v in qpos[:3])
        p.orientation.w, p.orientation.x, p.orientation.y, p.orientation.z = (float(v) for v in qpos[3:7])
        msg.body_scale = float(self.humanoid.dims.height / 1.75)
        return msg


class _ServiceCall:
    """A ``track_motion`` call under way (a :class:`~physguide_perception.sampling.PendingTrack`)."""

    def __init__(self, tracker: ServiceTracker, fut, done: threading.Event, n: int):
        self.tracker, self.fut, self.event, self.n = tracker, fut, done, n

    def done(self) -> bool:
        return self.event.is_set()

    def result(self) -> TrackOutcome:
        return self.tracker._outcome(self.tracker._wait(self.tracker.client, self.fut, self.event), self.n)


def _time_of(ns: int):
    from builtin_interfaces.msg import Time
    return Time(sec=int(ns) // 1_000_000_000, nanosec=int(ns) % 1_000_000_000)


def main(args=None) -> int:
    from physguide_physics.node_runtime import run_node
    return run_node(MotionEstimatorNode, args, label='motion_estimator: failed to start')


if __name__ == '__main__':
    raise SystemExit(main())
