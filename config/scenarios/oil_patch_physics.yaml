# The paper's oil-patch experiment (Section 5.3, Fig. 10-11) on the physics plant: a 3 kg four-wheel
# robot (l = 0.2 m, b = 0.2 m, r = 0.05 m; physics.robot: paper) tracks a 2 m circle at 0.6 m/s on
# dry concrete (mu 0.8) and drives through a pool of edible oil on the floor (mu 0.15, a disk of
# 0.5 m radius centred on the path 2 m of arc ahead, as in the oil_patch scenario). Nothing injects
# slip: it is what the contacts give (docs/physics.md). Motor speed, torque (acceleration) limits
# and lag on; small seeded sensor noise.
# Run it: wmr_bringup oil_patch_physics   (offline, beside the kinematic oil_patch: wmr_physics, docs/physics.md)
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
    plant: mujoco
    initial_pose: {x: 0.0, y: 0.0, yaw: 0.0}
    limits: {max_wheel_speed: 30.0, max_wheel_accel: 60.0, motor_time_constant: 0.05}
    physics:
      robot: paper
      floor: {sliding: 0.8, torsional: 0.003, rolling: 0.0006}          # dry concrete
      disks:
        # 2 m of arc along the circle centred at (0, 2): (2 sin 1, 2 - 2 cos 1); edible oil on concrete
        center_x: [1.682941969615793]
        center_y: [0.9193953882637205]
        radius: [0.5]
        sliding: [0.15]
        torsional: [0.0006]
        rolling: [0.0006]
      patch_edge_width: 0.05
    noise: {position_std: 0.0002, yaw_std: 0.001, speed_std: 0.005, yaw_rate_std: 0.005, encoder_std: 0.05, seed: 3}
    duration: 10.0
