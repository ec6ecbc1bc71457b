# @package _global_
# Non-stationary MountainCar (force_half at step 100): non-weak networks, the 22-point grid.
name: mountaincar_nonstationary_force_half
task: mountaincar
filter:
  strata: [low_mid, high_mid, near_perfect, perfect]
grid:
  eta: [-0.2, -0.1, -0.05, -0.03, -0.01, 0.0, 0.01, 0.03, 0.05, 0.1, 0.2]
  decay: [0.0, 0.01]
variant: force_half
switch_steps: [100]
