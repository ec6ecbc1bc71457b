# @package _global_
# Static CartPole on the 22 non-stationary points (the reference for the adaptation premium).
name: static_22
task: cartpole
filter:
  strata: [low_mid, high_mid, near_perfect, perfect]
grid:
  eta: [-0.2, -0.1, -0.05, -0.03, -0.01, 0.0, 0.01, 0.03, 0.05, 0.1, 0.2]
  decay: [0.0, 0.01]
