# @package _global_
# OFF->ON on non-stationary MountainCar (gravity_1_5x at step 100): plasticity only after the switch.
name: mountaincar_off_on_gravity_1_5x
task: mountaincar
filter:
  strata: [low_mid, high_mid, near_perfect, perfect]
grid:
  eta: [-0.2, -0.1, -0.05, -0.03, -0.01, 0.0, 0.01, 0.03, 0.05, 0.1, 0.2]
  decay: [0.0, 0.01]
variant: gravity_1_5x
switch_steps: [100]
protocol: off_on
