rosbag2_bagfile_information:
  compression_format: ''
  compression_mode: ''
  custom_data:
    wheelset_monitor.synth: '{"argv": ["synth", "-o", "bags/shifted", "--duration",
      "36", "--storage", "mcap", "--compress", "--namespace", "axle_1", "--seed",
      "4", "--shift", "mode_1=-0.5%"], "model": "AssumedModesModel", "natural_frequencies_hz":
      [89.08611815176931, 191.33094891868978], "damping_ratios": [0.02, 0.02], "samples":
      72000, "sample_rate_hz": 2000.0, "seed": 4}'
  duration:
    nanoseconds: 35900000000
  files:
  - duration:
      nanoseconds: 35900000000
    message_count: 720
    path: shifted.mcap
    starting_time:
      nanoseconds_since_epoch: 100099500000
  message_count: 720
  relative_file_paths:
  - shifted.mcap
  ros_distro: rosbags
  starting_time:
    nanoseconds_since_epoch: 100099500000
  storage_identifier: mcap
  topics_with_message_count:
  - message_count: 360
    topic_metadata:
      name: /axle_1/contact_force/batch
      offered_qos_profiles: []
      serialization_format: cdr
      type: std_msgs/msg/Float64MultiArray
      type_description_hash: 
        RIHS01_1025ddc6b9552d191f89ef1a8d2f60f3d373e28b283d8891ddcc974e8c55397f
  - message_count: 360
    topic_metadata:
      name: /axle_1/acceleration/batch
      offered_qos_profiles: []
      serialization_format: cdr
      type: std_msgs/msg/Float64MultiArray
      type_description_hash: 
        RIHS01_1025ddc6b9552d191f89ef1a8d2f60f3d373e28b283d8891ddcc974e8c55397f
  version: 9
