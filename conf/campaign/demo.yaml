# @package _global_
# The README's demo: all three conditions, 3 seeds, a small GA on CartPole (minutes).
name: demo
task:
  name: cartpole
  size_x: 10
  size_y: 10
seeds: [1000, 1001, 1002]
ga:
  population: 12
  generations: 8
compare_level: 0.9
