# @package _global_
# OFF->ON on non-stationary CartPole (heavy_pole at step 200): plasticity only after the switch.
name: off_on_heavy_pole
task: cartpole
filter:
  strata: [low_mid, high_mid, near_perfect, perfect]
grid:
  eta: [-0.2, -0.1, -0.05, -0.03, -0.01, 0.0, 0.01, 0.03, 0.05, 0.1, 0.2]
  decay: [0.0, 0.01]
variant: heavy_pole
switch_steps: [200]
protocol: off_on
