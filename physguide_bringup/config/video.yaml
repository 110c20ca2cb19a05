# The graph for recorded video: an image bag (physguide bag from-video writes one) played
# through keypoint_detector, motion_estimator and physics_tracker, the outputs recorded.
# `physguide video <file>` makes the bag, runs this graph and writes the BVH, videos and plots;
# it is usable directly:
#   physguide run -c video.yaml -p bag_player.bag=<image bag> -p bag_recorder.output=<new bag>
#   ros2 launch physguide_bringup graph.launch.py config:=<share>/config/video.yaml
# Playback is paced: the player lets at most max_in_flight images wait for the detector, so a
# detector slower than the video drops nothing (the run takes longer instead).
graph:
  name: physguide_video
  namespace: ""
  stop_when_finished: [bag_player]
  drain_s: 4.0                       # then as long as a node still works through its queue (drain_max_s)
  nodes:
    - name: bag_recorder
      executable: bag_recorder
      package: physguide_bringup
    - name: physics_tracker
      executable: physics_tracker
      package: physguide_physics
    - name: motion_estimator
      executable: motion_estimator
      package: physguide_perception
    - name: keypoint_detector
      executable: keypoint_detector
      package: physguide_perception
    - name: bag_player
      executable: bag_player
      package: physguide_bringup

bag_recorder:
  ros__parameters:
    output: build/video/outputs
    topics: [camera_info, keypoints, keypoints/world, keypoints/detector_status, joint_states, root_pose, contacts,
             tracking_status, motion/status, motion/kinematic, motion/camera_pose, body]
    storage: mcap
    qos_depth: 1000

physics_tracker:
  ros__parameters:
    body: ""
    height: 1.75
    publish_tf: false

motion_estimator:
  ros__parameters:
    body: ""
    height: 1.75
    camera_from_feet: true           # no camera pose given: height, pitch and roll from the feet
    flush_after_s: 2.0               # a slow detector leaves gaps between frames; not the end of the stream

keypoint_detector:
  ros__parameters:
    image_reliable: true
    image_qos_depth: 10

bag_player:
  ros__parameters:
    bag: ""
    rate: 1.0
    topics: [/image, /camera_info]
    publish_clock: true
    pace_topic: /keypoints/detector_status   # one status per image: the detector's answer
    pace_source: /image
    max_in_flight: 2
    wait_for_subscribers: true
    wait_for_topics: [/image, /camera_info, /keypoints/detector_status, /motion/status, /joint_states, /contacts,
                      /tracking_status, /root_pose]
    wait_timeout: 30.0
    start_delay: 1.5
