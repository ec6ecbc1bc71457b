# morphoplast reproduce scale=smoke|tenth|full [confirm=true] [executor=serial|processes|dask]
# The paper's programme: pools, every sweep, the random-RNN control, the three campaigns,
# then one report beside the published values. Resumable: run the same command again.
scale: smoke
confirm: false            # required when the projected cost is above one core-hour
compile: auto             # build the kernels ahead of time first: auto (above one core-hour) | true | false
executor: processes       # every step's executor group (serial | processes | dask)
out: outputs/reproduce/${scale}
tracking_uri: sqlite:///mlflow.db
n_boot: 10000             # bootstrap resamples of the analyses
rates: {}                 # per-core costs for the projection, e.g. {acrobot_point: 0.3}
