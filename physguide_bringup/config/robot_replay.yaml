# Replay a recorded run (joint_states, root_pose, contacts, tracking_status of the
# physics_tracker) through the robot retargeter and record the robot's commands.
#   physguide run -c robot_replay.yaml -p bag_player.bag=<bag> -p bag_recorder.output=<new bag>
graph:
  name: physguide_robot_replay
  namespace: ""
  stop_when_finished: [bag_player]
  drain_s: 3.5                       # longer than Fast DDS's 3 s heartbeat (see replay.yaml)
  nodes:
    - name: bag_recorder
      executable: bag_recorder
      package: physguide_bringup
    - name: robot_retargeter
      executable: robot_retargeter
      package: physguide_physics
    - name: bag_player
      executable: bag_player
      package: physguide_bringup

bag_recorder:
  ros__parameters:
    output: build/robot_replay_out    # must not exist yet
    topics: [robot/joint_states, robot/status, robot/root_pose, robot/joint_trajectory]
    storage: mcap
    qos_depth: 1000

robot_retargeter:
  ros__parameters:
    robot: g1
    model: ""
    data_dir: ""
    body: ""
    height: 1.75
    mass: 0.0
    fps: 30.0
    iterations: 3
    velocity_scale: 1.0
    cutoff_hz: 8.0
    limit_margin: 0.0
    use_root_pose: true
    use_contacts: true
    use_tracking_status: false      # recorded runs may lack it
    sync_timeout: 0.2
    input_timeout: 0.5
    publish_trajectory: true
    trajectory_horizon: 3
    frame_id: world
    qos_depth: 1000

bag_player:
  ros__parameters:
    bag: ""                         # required: the recorded run
    rate: 1.0
    loop: false
    start_offset: 0.0
    publish_clock: false
    wait_for_subscribers: true
    wait_for_topics: [joint_states, root_pose, contacts,          # the retargeter subscribes to its inputs,
                      robot/joint_states, robot/status, robot/joint_trajectory]   # the recorder to its outputs
    wait_timeout: 60.0               # a loaded machine may take long to start the retargeter
    start_delay: 2.0                # the retargeter matches the recorder's subscriptions meanwhile
