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

keypoints_check:
  ros__parameters:
    min_confidence: 0.3     # a keypoint counts as seen at or above this confidence
    min_keypoints: 6        # fewer seen keypoints: status low_confidence
    reliable: true          # false for best-effort (sensor-data) keypoint publishers
    qos_depth: 100
