# @package _global_
# Static CartPole over an abcd grid (EXTENSIONS.md E2): p <- (1-lambda) p + eta (A h + B a
# + C b + D T). A=1, B=C=D=0 is the published rule, so the published grid is the A=1, B=C=0
# slice. Analysed per parameter (oracle, regret, split-half CV, harm, effect sizes, signs).
name: abcd_static
task: cartpole
rule: abcd
filter:
  strata: [low_mid, high_mid, near_perfect, perfect]
grid:
  eta: [-0.05, -0.01, 0.0, 0.01, 0.05]
  decay: [0.0, 0.01]
  params:
    A: [1.0, 0.5]
    B: [-0.05, 0.0, 0.05]
    C: [-0.05, 0.0, 0.05]
    D: [0.0]
