# @package _global_
# Non-stationary Acrobot 20x20: lower-link mass doubles at step 50
name: acrobot_20x20_ns
task:
  name: acrobot
  size_x: 20
  size_y: 20
  variant: link2_mass_2x
  switch_step: 50
