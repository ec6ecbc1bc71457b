# morphoplast pool [task=cartpole|acrobot] n_seeds=N|n_valid=K out=DIR
# Network i is the genome of seed start_seed + i (published: CartPole 3000000 on 10x10,
# Acrobot 5000000 on 20x20); valid networks are kept with their baseline and stratum.
defaults:
  - _self_
  - executor: processes

task: cartpole
start_seed: null      # null: the task's published start seed
size_x: null          # null: the task's published grid (CartPole 10, Acrobot 20)
size_y: null
n_seeds: null         # sample seeds start_seed .. start_seed + n_seeds - 1 (null: 1000) ...
n_valid: null         # ... or sample seeds in order until this many networks are valid
growth_steps: 200
morphogens: 3
min_neurons: null      # null: 6 for the published CartPole / Acrobot pools, else the task's minimum (inputs + outputs)
min_edges: 5
episodes: 20          # baseline on reset seeds seed .. seed + episodes - 1
chunk: 500            # seeds per Parquet part (the unit of resume)
out: outputs/pools/${task}
input: null           # a genome JSON/JSONL file to pool instead of sampling (e.g. published genomes)
control:              # the random-RNN control pool instead (spec section 6)
  enabled: false
  source_pool: outputs/pools/cartpole
  kind: uniform           # uniform (published: U(0.01, 1) weights, weakly connected) | matched (EXTENSIONS.md E4)
  per_network: null       # null: 5 (uniform, published) or 10 (matched)
  seed: 7000000
limits:                   # bounds on one genome's development (over one: an error before work)
  max_cells: 250000       # grid cells, size_x * size_y (memory)
  max_growth_steps: 10000 # growth steps (time)
