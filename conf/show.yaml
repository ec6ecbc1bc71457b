# morphoplast show input=FILE out=FILE.png task=cartpole|acrobot
input: ???
out: development.png
task: cartpole
line: 0          # which input line to draw (0 = the first record)
steps: [2, 10]   # grid snapshots to draw; the last step is always added
