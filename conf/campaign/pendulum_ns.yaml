# @package _global_
# Non-stationary Pendulum-v1: the mass doubles at step 100
name: pendulum_10x10_ns
task:
  name: pendulum
  size_x: 10
  size_y: 10
  variant: mass_2x
  switch_step: 100
