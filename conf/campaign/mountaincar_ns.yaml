# @package _global_
# Non-stationary MountainCar-v0: the engine force halves at step 100
name: mountaincar_10x10_ns
task:
  name: mountaincar
  size_x: 10
  size_y: 10
  variant: force_half
  switch_step: 100
