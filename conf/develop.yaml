# morphoplast develop input=FILE out=FILE task=cartpole|acrobot
input: ???   # genome JSON, an object with "genome", or JSONL of either
out: ???     # JSONL, one line per input line, in input order
task: cartpole
