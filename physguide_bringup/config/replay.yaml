# Replay a recorded bag through the graph and record the outputs.
# Read by `physguide run --config` (pip mode) and launch/replay.launch.py.
# The bag to play and the output bag are parameters:
#   physguide run -c replay.yaml -p bag_player.bag:=<bag> -p bag_recorder.output:=<new bag>
graph:
  name: physguide_replay
  namespace: ""
  stop_when_finished: [bag_player]   # stop once the bag has been played ...
  drain_s: 3.5                       # ... and the last outputs had time to arrive (a reliable writer resends
                                     # a lost last sample at its next heartbeat: every 3 s in Fast DDS)
  nodes:
    - name: bag_recorder
      executable: bag_recorder
      package: physguide_bringup
    - name: keypoints_check
      executable: keypoints_check
      package: physguide_perception
    - name: bag_player
      executable: bag_player
      package: physguide_bringup

bag_recorder:
  ros__parameters:
    output: build/replay_out        # must not exist yet
    topics: [keypoints/checked, keypoints/status]
    storage: mcap
    qos_depth: 1000

keypoints_check:
  ros__parameters:
    min_confidence: 0.05    # the detection rule, the estimator's too: a keypoint counts as seen at
    min_keypoints: 8        # or above min_confidence; fewer than min_keypoints seen: low_confidence
    reliable: true
    qos_depth: 100

bag_player:
  ros__parameters:
    bag: ""                         # required: the bag directory to play
    rate: 1.0
    loop: false
    start_offset: 0.0
    publish_clock: true
    wait_for_subscribers: true      # start once the graph is connected: the check subscribes to the
    wait_for_topics: [keypoints, keypoints/status, keypoints/checked]   # input, the recorder to its outputs
    wait_timeout: 10.0
    start_delay: 0.5
