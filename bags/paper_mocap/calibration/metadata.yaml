rosbag2_bagfile_information:
  compression_format: ''
  compression_mode: ''
  custom_data: null
  duration:
    nanoseconds: 1995000000
  files:
  - duration:
      nanoseconds: 1995000000
    message_count: 400
    path: calibration.mcap
    starting_time:
      nanoseconds_since_epoch: 1700000000000000000
  message_count: 400
  relative_file_paths:
  - calibration.mcap
  ros_distro: rosbags
  starting_time:
    nanoseconds_since_epoch: 1700000000000000000
  storage_identifier: mcap
  topics_with_message_count:
  - message_count: 400
    topic_metadata:
      name: /mocap/bodies
      offered_qos_profiles: []
      serialization_format: cdr
      type: geometry_msgs/msg/PoseArray
      type_description_hash: 
        RIHS01_af0cc36d190e104d546d168d6b39df04fa4b4ccecf59cb4c9ed328d3d5004aa0
  version: 9
