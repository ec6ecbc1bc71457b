# @package _global_
# Static pendulum: non-weak networks of the pendulum pool, the 22-point grid (the reference of
# the adaptation premium). Pool: morphoplast pool task=pendulum n_seeds=N
name: pendulum_static
task: pendulum
filter:
  strata: [low_mid, high_mid, near_perfect, perfect]
grid:
  eta: [-0.2, -0.1, -0.05, -0.03, -0.01, 0.0, 0.01, 0.03, 0.05, 0.1, 0.2]
  decay: [0.0, 0.01]
