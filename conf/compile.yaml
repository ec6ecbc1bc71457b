# morphoplast compile [commands=[develop,evaluate]]
# Build, ahead of time, the kernels these commands call (for this CPU and these sources),
# so that they start without numba's JIT compiling or loading them; a command, or an
# argument type, without a matching build runs on the JIT as before.
commands: [develop, evaluate]
