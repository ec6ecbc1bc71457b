# @package _global_
# LunarLander-v3 10x10 on the gymnasium path (no twin; needs morphoplast[box2d]);
# fitness (mean + 200) / 400, clipped. Slow: size it down for a first run, e.g.
#   morphoplast campaign campaign=lunarlander seeds=[1000] ga.population=10 ga.generations=5
name: lunarlander_10x10
task:
  name: lunarlander
  size_x: 10
  size_y: 10
