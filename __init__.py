"""morphoplast: MorphoNAS developmental genomes, plastic controllers, population-scale studies."""

__version__ = "0.1.0"
