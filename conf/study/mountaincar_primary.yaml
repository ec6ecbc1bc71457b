# @package _global_
# MountainCar: the whole pool on the primary 75-point grid.
name: mountaincar_primary
task: mountaincar
grid:
  eta: [-0.05, -0.04, -0.03, -0.025, -0.02, -0.015, -0.01, -0.005, 0.0, 0.005, 0.01, 0.015, 0.02, 0.03, 0.05]
  decay: [0.0, 1.0e-5, 1.0e-4, 1.0e-3, 1.0e-2]
