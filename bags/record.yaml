# Extra params for recording the reference bags (make bags): every contract topic but /clock,
# which only repeats the stamps every message already carries, to keep bags/ under 5 MiB.
bag_recorder:
  ros__parameters:
    topics: [/reference, /reference/path, /odom, /joint_states, /slip_estimate, /wheel_cmd,
             /tracker/error, /tracker/cmd_twist, /sim/slip_truth, /sim/done]
