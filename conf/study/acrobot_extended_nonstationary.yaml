# @package _global_
# Acrobot extended micro-eta grid (nonstationary): 31 eta x 8 lambda.
name: acrobot_extended_nonstationary
task: acrobot
filter:
  strata: [low_mid, high_mid, near_perfect, perfect]
grid:
  eta: [-0.1, -0.05, -0.03, -0.02, -0.01, -0.007, -0.005, -0.003, -0.002, -0.001, -0.0007, -0.0005, -0.0003, -0.0001, -5.0e-5, 0.0,
        5.0e-5, 0.0001, 0.0003, 0.0005, 0.0007, 0.001, 0.002, 0.003, 0.005, 0.007, 0.01, 0.02, 0.03, 0.05, 0.1]
  decay: [0.0, 1.0e-4, 1.0e-3, 5.0e-3, 0.01, 0.02, 0.05, 0.1]
variant: link2_mass_2x
switch_steps: [50]
weight_changes: false  # the paper's Acrobot findings use rewards and lengths only: no |dw|, about 3x faster
