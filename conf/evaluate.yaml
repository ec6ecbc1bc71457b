# morphoplast evaluate input=FILE out=FILE task=cartpole|acrobot
#   seeds=[...] eta=[...] decay=[...] variant=none|gravity_2x|heavy_pole|link2_mass_2x
#   switch_step=N protocol=always|off_on
# Every (eta, decay) pair of the eta x decay product is a grid point. An input line may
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
rule: hebbian_decay
limits:                   # bounds on one genome's development (over one: an error line)
  max_cells: 250000       # grid cells, size_x * size_y (memory)
  max_growth_steps: 10000 # growth steps (time)
