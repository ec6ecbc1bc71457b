# @package _global_
# Non-stationary CartPole (heavy_pole at step 200): non-weak networks, the 22-point grid.
name: nonstationary_heavy_pole
task: cartpole
filter:
  strata: [low_mid, high_mid, near_perfect, perfect]
grid:
  eta: [-0.2, -0.1, -0.05, -0.03, -0.01, 0.0, 0.01, 0.03, 0.05, 0.1, 0.2]
  decay: [0.0, 0.01]
variant: heavy_pole
switch_steps: [200]
