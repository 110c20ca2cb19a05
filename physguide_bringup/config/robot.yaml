# The physguide graph for live input, through to a humanoid robot: keypoints ->
# keypoints_check, and keypoints (+ camera_info) -> motion_estimator -> (track_motion) ->
# physics_tracker -> joint_states, root_pose, contacts, tracking_status -> robot_retargeter.
# Read by `physguide run --config` (pip mode) and launch/robot.launch.py (ROS 2 installs).
# The robot's commands are on robot/joint_states (remap it to your controller's topic,
# e.g. remappings: {robot/joint_states: /lowcmd_joint_states}).
graph:
  name: physguide_robot
  namespace: ""
  nodes:
    - name: keypoints_check
      executable: keypoints_check
      package: physguide_perception
    - name: motion_estimator
      executable: motion_estimator
      package: physguide_perception
    - name: physics_tracker
      executable: physics_tracker
      package: physguide_physics
    - name: robot_retargeter
      executable: robot_retargeter
      package: physguide_physics
      remappings: {}

keypoints_check:
  ros__parameters:
    min_confidence: 0.05    # the detection rule, the estimator's too: a keypoint counts as seen at
    min_keypoints: 8        # or above min_confidence; fewer than min_keypoints seen: low_confidence
    reliable: true
    qos_depth: 100

motion_estimator:
  ros__parameters:
    models: ""              # folder with model.json + ONNX files; empty: the shipped models
    body: ""                # must match physics_tracker.body
    height: 1.75            # must match physics_tracker.height
    window: 16              # frames per estimate (H)
    stride: 2               # new frames between estimates (the live default; 4 for bags, see README)
    lookahead: 2            # newest frames kept uncommitted (future context)
    min_frames: 8           # frames a new track needs before its first estimate
    steps: 5                # reverse diffusion steps T
    guided: 1               # physics-guided steps s (the last s of T; the best of the measured s)
    gradient: true          # reprojection gradient in the denoiser's condition
    mirror: all             # average the networks over each window's mirror image: all, encoder or none
    physics: true           # false: kinematic output only (motion/kinematic), no tracking
    fallback: true          # commit the encoder mean's window where the denoised one fails and it does not
    max_gap: 15             # frames without a detection before the person counts as gone
    min_keypoints: 8        # keypoints a detection needs to count (fewer: treated as missing)
    seed: 0
    smooth: 2.0             # Gaussian smoothing (frames) of the final window's joint angles before tracking; 0: off
    smooth_root: 8.0        # the same for the root position (the camera's depth jitters most)
    landmark_weight: 0.7    # share of the detector's 3D keypoints in the final pose (0: encoder input only)
    landmark_depth_weight: 0.45   # the same along the camera's optical axis (depth)
    ground_reference: true  # move each window onto the floor before tracking (its lowest points)
    ground_quantile: 0.2    # the window's floor level: this quantile of its frames' lowest points
    level_feet: 1.0         # turn each window's standing feet toward a level sole (0: off)
    ground_band: 0.1        # then put each frame within this height (m) of the floor onto it (0: off)
    camera_height: 1.5      # camera pose in the world (z up, floor at z = 0) ...
    camera_pitch_deg: 0.0   # ... down positive
    camera_roll_deg: 0.0
    camera_yaw_deg: 0.0     # camera at the x-y origin looking along +x turned by this
    frame_id: world
    track_timeout_s: 5.0
    flush_after_s: 0.5      # commit pending frames after this long without input
    camera_wait_s: 2.0      # frames wait this long for the first camera_info
    reliable: true

physics_tracker:
  ros__parameters:
    body: ""
    height: 1.75
    mass: 0.0
    fps: 30.0
    substeps: 16
    residual_force: 0.3
    residual_torque: 0.1
    fail_error: 0.25
    foot_hz: 0.0            # swing-foot placement (Hz; 0: off; about 6 helps clean motion capture)
    stance_foot: 1.0        # ankle strategy: stance soles turned this share toward the reference's (0: off)
    frame_id: world
    publish_tf: true

robot_retargeter:
  ros__parameters:
    robot: g1               # g1 (Unitree G1 29 DoF), h1 (Unitree H1), or a mapping YAML file
    model: ""               # robot MJCF; empty: the mapping's model under the data folder
    data_dir: ""            # empty: $PHYSGUIDE_DATA, else ../shared/data
    body: ""                # human body JSON: the same as physics_tracker.body
    height: 1.75            # ... or the standard body of this height (m)
    mass: 0.0
    fps: 30.0
    iterations: 3           # QP steps per frame (more while a stance pin is off by > 1 mm)
    velocity_scale: 1.0     # fraction of the mapping's joint velocity limits
    cutoff_hz: 8.0          # low-pass on the human pose before the solver (Hz); 0: off
    limit_margin: 0.0       # rad kept clear of the joint limits
    use_root_pose: true
    use_contacts: true
    use_tracking_status: true
    sync_timeout: 0.2       # s a frame waits for its root_pose / contacts / tracking_status
    input_timeout: 0.5      # s without input -> status input_lost, robot holds
    publish_trajectory: true
    trajectory_horizon: 3   # points after the command, one frame apart
    frame_id: world
    qos_depth: 100
