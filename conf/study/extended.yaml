# @package _global_
# Extended CartPole sweep: non-weak networks + 500 weak, 31 eta x 8 lambda = 248 points.
name: extended
task: cartpole
filter:
  strata: [low_mid, high_mid, near_perfect, perfect]
  weak_sample: 500
grid:
  eta: [-0.5, -0.45, -0.4, -0.35, -0.3, -0.25, -0.2, -0.15, -0.1, -0.07, -0.05, -0.03, -0.02, -0.01, -0.005, 0.0,
        0.005, 0.01, 0.02, 0.03, 0.05, 0.07, 0.1, 0.15, 0.2, 0.25, 0.3, 0.35, 0.4, 0.45, 0.5]
  decay: [0.0, 1.0e-4, 1.0e-3, 5.0e-3, 0.01, 0.02, 0.05, 0.1]
