# @package _global_
# Static Acrobot 20x20
name: acrobot_20x20
task:
  name: acrobot
  size_x: 20
  size_y: 20
