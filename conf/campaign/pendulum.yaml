# @package _global_
# Pendulum-v1 10x10 (Box(1) torque in [-2, 2], E1 readout; fitness (mean + 1600) / 1600)
name: pendulum_10x10
task:
  name: pendulum
  size_x: 10
  size_y: 10
