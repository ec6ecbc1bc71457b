# @package _global_
# CartPole 10x10 (the paper's first campaign)
name: cartpole_10x10
task:
  name: cartpole
  size_x: 10
  size_y: 10
