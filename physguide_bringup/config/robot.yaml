# The physguide graph for live input, through to a humanoid robot: keypoints ->
# keypoints_check -> (estimator, track_motion) -> physics_tracker -> robot_retargeter.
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
    - name: physics_tracker
      executable: physics_tracker
      package: physguide_physics
    - name: robot_retargeter
      executable: robot_retargeter
      package: physguide_physics
      remappings: {}

keypoints_check:
  ros__parameters:
    min_confidence: 0.3
    min_keypoints: 6
    reliable: true
    qos_depth: 100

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
