# @package _global_
# MountainCarContinuous-v0 10x10 (Box(1) action, E1 readout; fitness mean / 90, clipped)
name: mountaincar_continuous_10x10
task:
  name: mountaincar_continuous
  size_x: 10
  size_y: 10
