# @package _global_
# Acrobot (20x20 pool), non-weak networks, the 22-point grid.
name: acrobot_static
task: acrobot
filter:
  strata: [low_mid, high_mid, near_perfect, perfect]
grid:
  eta: [-0.2, -0.1, -0.05, -0.03, -0.01, 0.0, 0.01, 0.03, 0.05, 0.1, 0.2]
  decay: [0.0, 0.01]
weight_changes: false  # the paper's Acrobot findings use rewards and lengths only: no |dw|, about 3x faster
