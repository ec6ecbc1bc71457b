# @package _global_
# The README's demo: all three conditions x 5 seeds, a reduced GA on CartPole (a few
# minutes on 2 cores; the full size is campaign=cartpole).
name: demo
task:
  name: cartpole
  size_x: 10
  size_y: 10
seeds: [1000, 1001, 1002, 1003, 1004]
ga:
  population: 30
  generations: 30
compare_level: 0.9
