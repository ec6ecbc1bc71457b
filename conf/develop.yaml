# morphoplast develop input=FILE out=FILE task=cartpole|acrobot
input: ???   # genome JSON, an object with "genome", or JSONL of either
out: ???     # JSONL, one line per input line, in input order
task: cartpole
limits:                   # bounds on one genome's development (over one: an error line)
  max_cells: 250000       # grid cells, size_x * size_y (memory)
  max_growth_steps: 10000 # growth steps (time)
