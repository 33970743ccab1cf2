# tracker: /odom + /reference + /slip_estimate -> /wheel_cmd (sensor_msgs/JointState velocities).
# Tuning guide: docs/tuning.md. Every parameter: docs/parameters.md.
tracker:
  ros__parameters:
    robot:
      wheel_radius: 0.05    # m
      track_width: 0.2      # m
    controller: sliding_mode          # sliding_mode | fuzzy_pid
    reaching_law: variable_exponent   # variable_exponent | double_power | exponential
    gains:
      preset: consistent              # paper | consistent | custom (then gains.mu11 ... gains.n2)
    slip_compensation: true
    min_traction: 0.1
    limits:
      max_wheel_speed: 150.0  # rad/s; both sides scale together (curvature kept)
      max_wheel_accel: 600.0  # rad/s^2
    sync: latest            # latest (real robot) | exact (lockstep simulation)
    odom_timeout: 0.5       # s, 0 disables
    reference_timeout: 0.5  # s, 0 disables
    slip_estimate_timeout: 0.5  # s, 0 disables
    watchdog_rate: 20.0     # Hz
    left_joints: [front_left_wheel_joint, rear_left_wheel_joint]
    right_joints: [front_right_wheel_joint, rear_right_wheel_joint]
    frame_id: base_link
