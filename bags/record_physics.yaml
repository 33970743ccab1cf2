# Extra params for recording bags/oil_patch_physics (make bags), after record.yaml's idea: to keep
# bags/ under 5 MiB, 6 s (the oil is reached at 2.4 s and left by 4.1 s) and neither /reference/path
# nor /tracker/cmd_twist (so the plant does not wait for a subscriber of the latter either).
bag_recorder:
  ros__parameters:
    topics: [/reference, /odom, /joint_states, /slip_estimate, /wheel_cmd, /tracker/error, /sim/slip_truth, /sim/done]
skid_steer_sim:
  ros__parameters:
    duration: 6.0
    startup:
      wait_for: ["/odom:3", "/joint_states:2", "/reference:2", "/slip_estimate:2", "/wheel_cmd:2",
                 "/tracker/error:1", "/sim/slip_truth:1"]
