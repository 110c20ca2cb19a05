# The demo graph: a keypoint bag (with camera_info and the camera's pose) through the estimator
# and the tracker, outputs recorded. Read by `physguide demo` (which sets the bag, the output
# and the body) and usable directly:
#   physguide run -c demo.yaml -p bag_player.bag:=<bag> -p bag_recorder.output:=<new bag>
graph:
  name: physguide_demo
  namespace: ""
  stop_when_finished: [bag_player]
  drain_s: 4.0                       # time for the estimator to commit the last frames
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
      remappings: {camera_pose: ground_truth/camera_pose}   # the synthetic bag carries the camera's pose
    - name: bag_player
      executable: bag_player
      package: physguide_bringup

bag_recorder:
  ros__parameters:
    output: build/demo/outputs
    topics: [joint_states, root_pose, contacts, tracking_status, motion/status, motion/kinematic, body]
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
    flush_after_s: 0.5

bag_player:
  ros__parameters:
    bag: ""
    rate: 1.0
    topics: [/keypoints, /camera_info, /ground_truth/camera_pose]
    publish_clock: true
    wait_for_subscribers: true
    wait_for_topics: [/keypoints, /camera_info,    # the estimator subscribes to its input, the recorder to
                      /motion/status, /joint_states, /contacts, /tracking_status, /root_pose]   # the outputs
    wait_timeout: 20.0
    start_delay: 1.5               # the recorder discovers the outputs meanwhile
