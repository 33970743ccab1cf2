# The paper's experiment (Section 5.3, Fig. 11) with the simulated plant standing in for the robot:
# a 2 m circle at 0.6 m/s; an oil patch (radius 0.5 m) centred on the path 2 m of arc ahead, so the
# front wheels reach its rim at about 2.4 s and the body centre at 2.5 s; motor speed, torque
# (acceleration) limits and lag on; small seeded sensor noise.
# Run it: wmr_bringup oil_patch   or   wmr_paper --scenario oil_patch
reference_generator:
  ros__parameters:
    use_sim_time: true
    time_origin: clock_zero
    trajectory: {kind: circle, speed: 0.6, yaw_rate: 0.3, start_x: 0.0, start_y: 0.0, start_yaw: 0.0}
    path: {duration: 21.0}
slip_observer:
  ros__parameters:
    use_sim_time: true
    sync_tolerance: 0.0
tracker:
  ros__parameters:
    use_sim_time: true
    sync: exact
    gains: {preset: consistent}
    limits: {max_wheel_speed: 30.0, max_wheel_accel: 60.0}
bag_recorder:
  ros__parameters:
    use_sim_time: true
skid_steer_sim:
  ros__parameters:
    initial_pose: {x: 0.0, y: 0.0, yaw: 0.0}
    limits: {max_wheel_speed: 30.0, max_wheel_accel: 60.0, motor_time_constant: 0.05}
    slip:
      patches:
        # 2 m of arc along the circle centred at (0, 2): (2 sin 1, 2 - 2 cos 1)
        center_x: [1.682941969615793]
        center_y: [0.9193953882637205]
        radius: [0.5]
        longitudinal: [0.5]
        lateral: [0.1]
        edge_width: 0.05
    # Motion-capture-grade pose noise (0.2 mm, 1 mrad): the observer differentiates the pose, so with
    # 1 mm and 2 mrad its sigma estimate is four times noisier (docs/tuning.md).
    noise: {position_std: 0.0002, yaw_std: 0.001, speed_std: 0.005, yaw_rate_std: 0.005, encoder_std: 0.05, seed: 3}
    duration: 10.0
