# wmr_tune's default held-out cases: 6 random initial poses and slip levels on the shortened
# circle of tune_train.yaml, none of them a training case. docs/tuning.md §5.
base: paper_circle
runs: 6
seed: 2024
overrides:
  skid_steer_sim.duration: 8.0
  skid_steer_sim.slip.step_times: [4.0]
  skid_steer_sim.slip.perturbation.amplitude: 0.0
parameters:
  skid_steer_sim.initial_pose.yaw: {uniform: [0.0, 2.5]}
  skid_steer_sim.initial_pose.x: {uniform: [1.5, 3.0]}
  skid_steer_sim.slip.step_left: {uniform: [0.1, 0.5]}
  skid_steer_sim.slip.step_right: {uniform: [0.1, 0.5]}
