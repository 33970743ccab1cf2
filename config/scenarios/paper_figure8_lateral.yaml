# Table 2 with the lateral-feedback extension (tracker lateral_gain = 1.0, not in the paper): the
# paper's law cannot remove a lateral offset where omega_r = 0, and the figure 8 starts at such a point.
# Run it: wmr_bringup paper_figure8_lateral   (ROS nodes, lockstep)   or   wmr_paper --scenario paper_figure8_lateral   (offline)
# Paper Section 5.1: desired start pose (3, 1, 1), actual (2, 1, 2) -- an error of (-1, 0, +1)
# applied here to the reference's start; slip 0.4 on both sides from 20 s; a +-0.05 perturbation
# from 32 s to 35 s (seeded sine, see wmr_slip_control/core/slip.py).
reference_generator:
  ros__parameters:
    use_sim_time: true
    time_origin: clock_zero
    trajectory: {kind: figure8, amplitude_x: 30.0, amplitude_y: 30.0, frequency_x: 0.1}
slip_observer:
  ros__parameters:
    use_sim_time: true
    sync_tolerance: 0.0       # lockstep: /odom and /joint_states carry equal stamps
bag_recorder:
  ros__parameters:
    use_sim_time: true
tracker:
  ros__parameters:
    use_sim_time: true
    sync: exact               # lockstep: act only on the reference and estimate of the same stamp
    gains: {preset: consistent}
    lateral_gain: 1.0
skid_steer_sim:
  ros__parameters:
    initial_pose: {x: -1.0, y: 0.0, yaw: 1.4636476090008061}  # reference start (0, 0, atan2(1.5, 3)) + (-1, 0, +1)
    slip:
      step_times: [20.0]
      step_left: [0.4]
      step_right: [0.4]
      step_sigma: [0.0]
      perturbation: {start: 32.0, end: 35.0, amplitude: 0.05, frequency: 1.0, seed: 7}
    duration: 40.0
