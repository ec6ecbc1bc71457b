# @package _global_
# Matched random-RNN control (EXTENSIONS.md E4) on the 75 points: first build its pool with
#   morphoplast pool control.enabled=true control.kind=matched out=outputs/pools/control_matched
# (control.per_network: 10 by default); compare with the uniform control (study=control).
name: control_matched
task: cartpole
pool: outputs/pools/control_matched
grid:
  eta: [-0.05, -0.04, -0.03, -0.025, -0.02, -0.015, -0.01, -0.005, 0.0, 0.005, 0.01, 0.015, 0.02, 0.03, 0.05]
  decay: [0.0, 1.0e-5, 1.0e-4, 1.0e-3, 1.0e-2]
