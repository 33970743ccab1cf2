# bag_recorder: writes every listed topic to a rosbag2 directory (metadata.yaml + MCAP).
bag_recorder:
  ros__parameters:
    output: wmr_run
    overwrite: false
    topics: [/reference, /reference/path, /odom, /joint_states, /slip_estimate, /wheel_cmd,
             /tracker/error, /tracker/cmd_twist, /sim/slip_truth, /clock, /sim/done]
    compression: zstd       # none | zstd (per MCAP chunk)
    stop_topic: /sim/done   # '' disables
    drain_time: 0.5         # s
    discovery_timeout: 10.0 # s
