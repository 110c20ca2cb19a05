# The physguide node graph for live input: keypoints (and camera_info) arrive
# from a detector or an external publisher. Read by `physguide run --config`
# (pip mode) and by launch/graph.launch.py (ROS 2 installs).
#
# graph.nodes lists the nodes; each node's parameters are in the usual
# <node name>: ros__parameters: block below. Override a value from the command
# line with `physguide run -c graph.yaml -p keypoints_check.min_keypoints=8`.
graph:
  name: physguide
  namespace: ""
  nodes:
    - name: keypoints_check
      executable: keypoints_check
      package: physguide_perception
      remappings: {}
    - name: physics_tracker
      executable: physics_tracker
      package: physguide_physics

keypoints_check:
  ros__parameters:
    min_confidence: 0.3     # a keypoint counts as seen at or above this confidence
    min_keypoints: 6        # fewer seen keypoints: status low_confidence
    reliable: true          # false for best-effort (sensor-data) keypoint publishers
    qos_depth: 100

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
    frame_id: world
    publish_tf: true
