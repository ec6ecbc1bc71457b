# @package _global_
# Primary CartPole sweep: the whole pool on the 75-point grid.
name: primary
task: cartpole
grid:
  eta: [-0.05, -0.04, -0.03, -0.025, -0.02, -0.015, -0.01, -0.005, 0.0, 0.005, 0.01, 0.015, 0.02, 0.03, 0.05]
  decay: [0.0, 1.0e-5, 1.0e-4, 1.0e-3, 1.0e-2]
