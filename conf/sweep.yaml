# morphoplast sweep study=primary|extended|nonstationary_heavy_pole|... [overrides]
# Every experiment of spec section 6 is a study config in conf/study/.
defaults:
  - _self_
  - executor: processes
  - study: primary

name: ???                   # set by the study
task: cartpole
pool: outputs/pools/${task}
filter:
  strata: null              # e.g. [low_mid, high_mid, near_perfect, perfect]; null = all
  weak_sample: null         # add this many weak networks (seeded sample)
  per_stratum: null         # keep at most this many per stratum (seeded sample)
  limit: null               # first N networks after filtering
  sample_seed: 0
grid:
  eta: [0.0]
  decay: [0.0]
seeds: ${range:42,62}
variant: null               # gravity_2x | heavy_pole | link2_mass_2x
switch_steps: null          # list; null = the variant's default; several = dose-response
protocol: always            # always | off_on
rule: hebbian_decay
weight_changes: true        # false: rewards and lengths only (the |dw| columns NaN): the same
                            # episodes, only the neurons that reach an output run
backend: compiled           # compiled: the reference's bits; fast: opt-in, faster, not the
                            # reference's bits (agreement: benchmarks/bench_fast.py)
chunk: 50                   # networks per Parquet part (the unit of resume)
out: outputs/sweeps/${name}
analyze: true               # analyse when done (morphoplast analyze)
import: null                # a published sweep file or directory: import it instead of evaluating
import_name: null           # the imported sweep's name (default: the file's stem)
analysis_out: outputs/analysis/${name}
tracking_uri: sqlite:///mlflow.db
mlflow_experiment: sweeps
