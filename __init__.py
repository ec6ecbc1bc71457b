"""morphoplast: MorphoNAS developmental genomes, plastic controllers, population-scale studies."""

from ._kernel_cache import use_digest_cache_dir
from ._startup import defer_scipy_linalg

__version__ = "0.1.0"

use_digest_cache_dir()  # before any kernel module is imported: numba reads it then
defer_scipy_linalg()
