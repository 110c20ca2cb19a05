rosbag2_bagfile_information:
  compression_format: ''
  compression_mode: ''
  custom_data: null
  duration:
    nanoseconds: 4266666667
  files:
  - duration:
      nanoseconds: 4266666667
    message_count: 645
    path: walk_cmu_007_05.mcap
    starting_time:
      nanoseconds_since_epoch: 1700000000000000000
  message_count: 645
  relative_file_paths:
  - walk_cmu_007_05.mcap
  ros_distro: rosbags
  starting_time:
    nanoseconds_since_epoch: 1700000000000000000
  storage_identifier: mcap
  topics_with_message_count:
  - message_count: 129
    topic_metadata:
      name: /keypoints
      offered_qos_profiles: []
      serialization_format: cdr
      type: physguide_msgs/msg/Keypoints2D
      type_description_hash: 
        RIHS01_62670257d298ca3030fdb3da6ce8be428a87f015348620ad8c81836727d6d9e3
  - message_count: 129
    topic_metadata:
      name: /camera_info
      offered_qos_profiles: []
      serialization_format: cdr
      type: sensor_msgs/msg/CameraInfo
      type_description_hash: 
        RIHS01_b3dfd68ff46c9d56c80fd3bd4ed22c7a4ddce8c8348f2f59c299e73118e7e275
  - message_count: 129
    topic_metadata:
      name: /ground_truth/motion
      offered_qos_profiles: []
      serialization_format: cdr
      type: physguide_msgs/msg/HumanMotion
      type_description_hash: 
        RIHS01_d35e885a22adff2b39109bc583a16d26e3fc28d96e6740722b5517918ceffbb3
  - message_count: 129
    topic_metadata:
      name: /ground_truth/joint_states
      offered_qos_profiles: []
      serialization_format: cdr
      type: sensor_msgs/msg/JointState
      type_description_hash: 
        RIHS01_a13ee3a330e346c9d87b5aa18d24e11690752bd33a0350f11c5882bc9179260e
  - message_count: 129
    topic_metadata:
      name: /ground_truth/camera_pose
      offered_qos_profiles: []
      serialization_format: cdr
      type: geometry_msgs/msg/PoseStamped
      type_description_hash: 
        RIHS01_10f3786d7d40fd2b54367835614bff85d4ad3b5dab62bf8bca0cc232d73b4cd8
  version: 9
