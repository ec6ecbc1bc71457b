# @package _global_
# Non-stationary CartPole (gravity_2x at step 200): non-weak networks, the 22-point grid.
name: nonstationary_gravity_2x
task: cartpole
filter:
  strata: [low_mid, high_mid, near_perfect, perfect]
grid:
  eta: [-0.2, -0.1, -0.05, -0.03, -0.01, 0.0, 0.01, 0.03, 0.05, 0.1, 0.2]
  decay: [0.0, 0.01]
variant: gravity_2x
switch_steps: [200]
