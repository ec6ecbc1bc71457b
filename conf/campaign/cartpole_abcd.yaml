# @package _global_
# CartPole 10x10 with the ABCD rule (EXTENSIONS.md E2): condition C evolves eta and lambda
# under the rule's defaults (A = 1, B = C = D = 0: the published rule, bit for bit), and
# condition D also evolves A, B, C and D as genes after eta and lambda.
name: cartpole_abcd
task:
  name: cartpole
  size_x: 10
  size_y: 10
  rule: abcd
conditions: [C, D]
plasticity:
  D:
    genes:
      A: {range: [-1.0, 1.0], sigma: 0.1}
      B: {range: [-1.0, 1.0], sigma: 0.1}
      C: {range: [-1.0, 1.0], sigma: 0.1}
      D: {range: [-1.0, 1.0], sigma: 0.1}
