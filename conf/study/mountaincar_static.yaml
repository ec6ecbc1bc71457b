# @package _global_
# Static mountaincar: non-weak networks of the mountaincar pool, the 22-point grid (the reference of
# the adaptation premium). Pool: morphoplast pool task=mountaincar n_seeds=N
name: mountaincar_static
task: mountaincar
filter:
  strata: [low_mid, high_mid, near_perfect, perfect]
grid:
  eta: [-0.2, -0.1, -0.05, -0.03, -0.01, 0.0, 0.01, 0.03, 0.05, 0.1, 0.2]
  decay: [0.0, 0.01]
