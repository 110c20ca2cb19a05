# The physguide node graph for camera input: images (and camera_info) arrive
# from a camera driver or `physguide bag play` of a bag written by
# `physguide bag from-video`; keypoint_detector turns each image into
# keypoints, and the rest is the graph of graph.yaml.
#
#   physguide run -c physguide_bringup/config/camera.yaml
#   ros2 launch physguide_bringup graph.launch.py config:=<share>/config/camera.yaml
#
# Only the detector's parameters are listed here; the other nodes start with
# their declared defaults (override with -p node.param=value).
graph:
  name: physguide_camera
  namespace: ""
  nodes:
    - name: keypoint_detector
      executable: keypoint_detector
      package: physguide_perception
      remappings: {}
    - name: keypoints_check
      executable: keypoints_check
      package: physguide_perception
    - name: motion_estimator
      executable: motion_estimator
      package: physguide_perception
    - name: physics_tracker
      executable: physics_tracker
      package: physguide_physics

keypoint_detector:
  ros__parameters:
    detector: mediapipe_pose        # the model ships inside the mediapipe wheel; nothing is downloaded
    static_image_mode: false        # false: track the person across frames (video); true: detect in every image
    model_complexity: 1             # MediaPipe landmark model (the wheel ships 1, "full")
    smooth_landmarks: true          # temporal smoothing (video mode)
    min_detection_confidence: 0.5   # person detector score needed to report a person
    min_tracking_confidence: 0.5    # below this in video mode the person is detected again
    image_reliable: false           # sensor-data QoS (best effort) on image and camera_info
    image_qos_depth: 5              # older images are skipped when the detector falls behind
    qos_depth: 100                  # keypoints and keypoints/detector_status (reliable)
