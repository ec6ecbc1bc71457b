"""morphoplast: MorphoNAS developmental genomes, plastic controllers, population-scale studies."""

from ._kernel_cache import drop_stale_kernel_caches

__version__ = "0.1.0"

drop_stale_kernel_caches()  # before any kernel module loads its numba cache
