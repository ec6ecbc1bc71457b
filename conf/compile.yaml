# morphoplast compile [commands=[develop]]
# Build, ahead of time, the kernels these commands call (for this CPU and these sources),
# so that they start without numba's JIT; a command without a matching build uses the JIT.
commands: [develop]
