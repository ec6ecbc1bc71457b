# @package _global_
# Non-stationary Acrobot: lower-link mass doubles at step 50; the 22-point grid.
name: acrobot_nonstationary
task: acrobot
filter:
  strata: [low_mid, high_mid, near_perfect, perfect]
grid:
  eta: [-0.2, -0.1, -0.05, -0.03, -0.01, 0.0, 0.01, 0.03, 0.05, 0.1, 0.2]
  decay: [0.0, 0.01]
variant: link2_mass_2x
switch_steps: [50]
weight_changes: false  # the paper's Acrobot findings use rewards and lengths only: no |dw|, about 3x faster
