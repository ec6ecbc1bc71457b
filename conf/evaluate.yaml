# morphoplast evaluate input=FILE out=FILE task=cartpole|acrobot
#   seeds=[...] eta=[...] decay=[...] variant=none|gravity_2x|heavy_pole|link2_mass_2x
#   switch_step=N protocol=always|off_on
# Every (eta, decay, params...) tuple of the product is a grid point (rule=abcd params.A=[1,0.5]). An input line may
# carry its own eta, decay, seeds (or pool_eval_seeds) and switch; they replace these.
input: ???
out: ???
task: cartpole
seeds: ${range:42,62}
eta: [0.0]
decay: [0.0]
variant: none
switch_step: null   # null: the variant's default (CartPole 200, Acrobot 50)
protocol: always
weight_changes: true     # false: rewards and lengths only, the |dw| fields null; the kernels
                         # then run only the neurons that reach an output (GA fitness does)
backend: compiled        # compiled: the reference's bits; fast: opt-in, faster, not the
                         # reference's bits (agreement: benchmarks/bench_fast.py)
rule: hebbian_decay      # hebbian_decay | abcd | oja | morphogen_signed | modulated
params:                  # the rule's named parameters, each a list (grid axis); null: default
  A: null                # abcd: p <- (1-lambda) p + eta (A h + B a + C b + D T)
  B: null
  C: null
  D: null
  w_max: null            # any rule: |w0 + p| clipped to w_max after each update
  tau: null              # modulated: eligibility time constant (>= 1)
  beta: null             # modulated: running-reward-mean rate
  neuron: null           # modulated: 0 reward factor, 1 modulatory neuron
  g0: null               # morphogen_signed: gain per dominant morphogen, in [-1, 1]
  g1: null
  g2: null
  g3: null
limits:                   # bounds on one genome's development (over one: an error line)
  max_cells: 250000       # grid cells, size_x * size_y (memory)
  max_growth_steps: 10000 # growth steps (time)
