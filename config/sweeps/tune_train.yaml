# wmr_tune's default training cases: the paper's circle shortened to 8 s, slip onset at 4 s;
# two initial headings (error +1 rad as in the paper, and -0.7 rad) x left slip 0.2/0.4 x right
# slip 0.2/0.4 = 8 cases. docs/tuning.md §5.
base: paper_circle
overrides:
  skid_steer_sim.duration: 8.0
  skid_steer_sim.slip.step_times: [4.0]
  skid_steer_sim.slip.perturbation.amplitude: 0.0
parameters:
  skid_steer_sim.initial_pose.yaw: {values: [2.0, 0.3]}
  skid_steer_sim.slip.step_left: {values: [0.2, 0.4]}
  skid_steer_sim.slip.step_right: {values: [0.2, 0.4]}
