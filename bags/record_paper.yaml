# The paper runs end 2 s after the perturbation (32-35 s) instead of at 40 s, to keep bags/ under 5 MiB.
skid_steer_sim:
  ros__parameters:
    duration: 37.0
