# morphoplast analyze sweep=NAME|DIR (or sweep=[a,b,...]) [roles=...] [pools=...]
sweep: ???
roles: null   # e.g. {static: static_22, nonstationary: [nonstationary_heavy_pole, nonstationary_gravity_2x],
              #       off_on: [off_on_heavy_pole], always: [nonstationary_heavy_pole]}
              # controls: [primary, control, control_matched]: plasticity benefit, MorphoNAS first
pools: null   # e.g. {developmental: outputs/pools/cartpole, random: outputs/pools/control}
              # (+ matched: outputs/pools/control_matched: competence of all three with CIs)
out: null     # default outputs/analysis/<sweep names>
n_boot: 10000 # bootstrap resamples (Cohen's d CIs; the oracle CIs use 10,000 with seed 42 too)
tracking_uri: sqlite:///mlflow.db
mlflow_experiment: sweeps
