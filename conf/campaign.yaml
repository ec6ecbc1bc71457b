# morphoplast campaign [campaign=cartpole|acrobot|acrobot_ns|cartpole_abcd|demo|...] [overrides]
# One command runs a whole campaign: every condition x every seed, one MLflow run each.
defaults:
  - _self_
  - campaign: cartpole
  - executor: processes

name: ???                  # the MLflow experiment (set by the campaign preset)
task:
  name: cartpole
  size_x: 10               # initial genomes' grid (evolution can change it)
  size_y: 10
  growth_steps: 200
  morphogens: 3
  episode_seeds: ${range:42,62}
  variant: null            # e.g. link2_mass_2x for the non-stationary Acrobot campaign
  switch_step: null
  rule: hebbian_decay
backend: compiled          # compiled: the reference's bits; fast: opt-in, faster, not the
                           # reference's bits (experiment ${name}-fast, directory out/fast)
conditions: [A, B, C]
seeds: ${range:1000,1030}  # run seeds: default_rng(seed) draws generation 0, default_rng(seed*10000+g) breeds g+1
ga:
  population: 50
  generations: 200         # after the initial one
  parents_fraction: 0.2
  elites: 2
  mutation_rate: 0.3
  ties: reference          # reference (published, numpy's x86-simd-sort order) | stable | random
operators:
  crossover: morphonas     # morphonas | uniform (DEAP cxUniform on the flat vector)
  mutation: morphonas      # morphonas | gaussian | polynomial (DEAP, flat vector)
  indpb: 0.1
  sigma: 0.05
  eta_poly: 20.0
plasticity:                # per condition overrides (null: the paper's value for the task),
  B:                       # e.g. plasticity.C.eta_range=[-0.1,0.1]; lambda values lie in [0, 1]
    eta: null
    decay: null
  C:
    eta_range: null
    decay_range: null
    eta_sigma: null
    decay_sigma: null
  D:                       # C's eta and lambda genes plus the rule's named parameters
    eta_range: null        # (task.rule), e.g. genes: {A: {range: [-1, 1], sigma: 0.1}}
    decay_range: null
    eta_sigma: null
    decay_sigma: null
    genes: null
out: outputs/campaigns/${name}
tracking_uri: sqlite:///mlflow.db
artifact_root: mlartifacts
progress: true
compare: true              # write the compare report when the campaign ends
compare_level: 0.75        # fitness level for "generations to reach"
# Other encodings of the same controller (EXTENSIONS.md E3; README "Encodings"):
encoding: morphonas        # morphonas | neat | hyperneat | direct
neat:                      # neat and hyperneat (the CPPN evolves by these NEAT settings)
  config: null             # a neat-python config file instead (checked against E3)
  compatibility_threshold: 3.0
  conn_add_prob: 0.5
  conn_delete_prob: 0.2
  node_add_prob: 0.2
  node_delete_prob: 0.1
  weight_mutate_rate: 0.8
  weight_mutate_power: 0.5
  weight_replace_rate: 0.1
  initial_connection: full_direct
  max_stagnation: 15
  species_elitism: 2
  elitism: 2
  survival_threshold: 0.2
  cppn_activations: tanh sin gauss sigmoid identity abs   # hyperneat only
  threshold: 0.2           # hyperneat: an edge where |CPPN output| > threshold
direct:                    # a fixed random topology (from the run seed), weights = genome
  neurons: 20
  density: 0.2
  weight_max: 1.0
  indpb: 0.1
  sigma: 0.2
