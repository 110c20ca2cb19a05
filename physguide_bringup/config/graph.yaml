# The physguide node graph for live input: keypoints (and camera_info) arrive
# from a detector or an external publisher. Read by `physguide run --config`
# (pip mode) and by launch/graph.launch.py (ROS 2 installs).
#
# graph.nodes lists the nodes; each node's parameters are in the usual
# <node name>: ros__parameters: block below. Override a value from the command
# line with `physguide run -c graph.yaml -p keypoints_check.min_keypoints=10`.
graph:
  name: physguide
  namespace: ""
  nodes:
    - name: keypoints_check
      executable: keypoints_check
      package: physguide_perception
      remappings: {}
    - name: motion_estimator
      executable: motion_estimator
      package: physguide_perception
    - name: physics_tracker
      executable: physics_tracker
      package: physguide_physics

keypoints_check:
  ros__parameters:
    min_confidence: 0.05    # the detection rule, the estimator's too: a keypoint counts as seen at
    min_keypoints: 8        # or above min_confidence; fewer than min_keypoints seen: low_confidence
    reliable: true          # false for best-effort (sensor-data) keypoint publishers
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
    body: ""                # bodies/<id>.json from physguide data build; empty: standard body
    height: 1.75            # standard body's height (m)
    mass: 0.0               # kg; 0: BMI 22
    fps: 30.0
    substeps: 16            # 480 Hz simulation
    residual_force: 0.3     # residual root force bound x body weight (< 1: cannot float)
    residual_torque: 0.1    # residual root torque bound x body weight x height
    fail_error: 0.25        # m, mean joint distance at which a frame fails
    foot_hz: 0.0            # swing-foot placement (Hz; 0: off; about 6 helps clean motion capture)
    stance_foot: 1.0        # ankle strategy: stance soles turned this share toward the reference's (0: off)
    frame_id: world
    publish_tf: true
