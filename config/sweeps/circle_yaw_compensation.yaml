# The issue's example: 40 initial headings (shared) x slip compensation on/off = 80 runs of the
# paper's circle. Run: wmr_sweep config/sweeps/circle_yaw_compensation.yaml --output out/sweeps/yaw
base: paper_circle
runs: 40
seed: 11
parameters:
  skid_steer_sim.initial_pose.yaw: {uniform: [1.0, 3.0]}
  tracker.slip_compensation: {values: [true, false]}
