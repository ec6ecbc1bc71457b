# @package _global_
# MountainCar-v0 10x10 (EXTENSIONS.md E1: sparse reward; fitness (mean + 200) / 90, clipped)
name: mountaincar_10x10
task:
  name: mountaincar
  size_x: 10
  size_y: 10
