# @package _global_
# CartPole 10x10, encoding neat (EXTENSIONS.md E3): same controller, evaluator, fitness and A/B/C
name: cartpole_neat
encoding: neat
task:
  name: cartpole
  size_x: 10
  size_y: 10
