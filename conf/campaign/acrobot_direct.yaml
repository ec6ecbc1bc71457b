# @package _global_
# Acrobot 20x20, encoding direct (EXTENSIONS.md E3): same controller, evaluator, fitness and A/B/C
name: acrobot_direct
encoding: direct
task:
  name: acrobot
  size_x: 20
  size_y: 20
