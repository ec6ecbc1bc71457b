# @package _global_
# Dose-response: heavy pole switching at 100..400 steps, anti-Hebbian etas, lambda 0.01.
name: dose_response
task: cartpole
filter:
  strata: [low_mid, high_mid, near_perfect, perfect]
grid:
  eta: [-0.2, -0.1, -0.05, -0.03, -0.01, 0.0]
  decay: [0.01]
variant: heavy_pole
switch_steps: [100, 200, 300, 400]
