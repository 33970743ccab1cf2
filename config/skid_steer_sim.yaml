# skid_steer_sim: the simulated four-wheel skid-steer base. Publishes /odom, /joint_states,
# /sim/slip_truth, /clock and /sim/done; reads /wheel_cmd. Every parameter: docs/parameters.md.
skid_steer_sim:
  ros__parameters:
    plant: kinematic        # or mujoco: slip from contact friction (physics.*, docs/physics.md)
    robot:
      wheel_radius: 0.05    # m
      track_width: 0.2      # m
      wheelbase: 0.2        # m
    limits:
      max_wheel_speed: 150.0    # rad/s
      max_wheel_accel: 600.0    # rad/s^2
      motor_time_constant: 0.0  # s
    initial_pose: {x: 0.0, y: 0.0, yaw: 0.0}
    slip:
      step_times: []
      step_left: []
      step_right: []
      step_sigma: []
      perturbation: {start: 32.0, end: 35.0, amplitude: 0.0, frequency: 1.0, seed: 0}
      patches:
        center_x: []
        center_y: []
        radius: []
        longitudinal: []
        lateral: []
        edge_width: 0.05
    noise: {position_std: 0.0, yaw_std: 0.0, speed_std: 0.0, yaw_rate_std: 0.0, encoder_std: 0.0, seed: 0}
    physics:                # plant: mujoco only
      robot: paper          # masses, inertias, motors: paper, husky or custom (the values below)
      body_mass: 2.6        # kg, chassis without wheels
      body_inertia: [0.01005333, 0.01492833, 0.02220833]   # kg m^2
      com_height: 0.0       # m above the axles
      wheel_mass: 0.1       # kg
      wheel_inertia: 0.000125  # kg m^2 about the axle
      servo: {gain: 0.2, max_torque: 0.5}   # N m s/rad, N m per wheel
      floor: {sliding: 0.8, torsional: 0.003, rolling: 0.0006}   # dry concrete
      disks: {center_x: [], center_y: [], radius: [], sliding: [], torsional: [], rolling: []}
      rectangles: {center_x: [], center_y: [], half_length: [], half_width: [], yaw: [], sliding: [],
                   torsional: [], rolling: []}
      patch_edge_width: 0.05    # m
      slope: 0.0            # rad
      slope_direction: 0.0  # rad, downhill heading in odom
      noslip_iterations: 0  # MuJoCo's noslip post-solver (docs/physics.md)
    control_period: 0.01    # s (100 Hz)
    duration: 40.0          # s
    max_substep: 0.001      # s
    lockstep: true
    lockstep_timeout: 2.0   # s (wall clock)
    realtime_factor: 1.0    # without lockstep
    publish_clock: true
    startup:
      # every subscriber of a full run (wmr_bringup: observer, tracker and the recorder)
      wait_for: ["/odom:3", "/joint_states:2", "/reference:2", "/slip_estimate:2", "/wheel_cmd:2",
                 "/tracker/error:1", "/tracker/cmd_twist:1", "/sim/slip_truth:1"]
      command_publishers: 1
      timeout: 30.0         # s
      # s: the graph being complete means this node has discovered every endpoint, not that every
      # other pair has matched yet; in lockstep a first message lost to a late match stalls a step
      settle_time: 2.0
    joints: [front_left_wheel_joint, rear_left_wheel_joint, front_right_wheel_joint, rear_right_wheel_joint]
    odom_frame: odom
    base_frame: base_link
