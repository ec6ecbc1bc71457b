"""Genomes and their growth into networks (spec sections 1-3)."""

from .genome import Genome, GenomeError, decode, encode, load, loads, random_genome, save
from .grow import develop, develop_snapshots
from .network import Connections, Network, controller_network
from .variation import crossover, mutate

__all__ = [
    "Connections",
    "Genome",
    "GenomeError",
    "Network",
    "controller_network",
    "crossover",
    "decode",
    "develop",
    "develop_snapshots",
    "encode",
    "grow_network",
    "load",
    "loads",
    "mutate",
    "random_genome",
    "save",
]


def grow_network(
    genome: Genome, input_dim: int, output_dim: int, dominant: bool = False
) -> Network:
    """Genome -> controller network for a task with these observation/action sizes; with
    ``dominant``, carrying each neuron's dominant morphogen (the same network)."""
    if dominant:
        from .dominant import develop_with_dominant

        return develop_with_dominant(genome, input_dim, output_dim)
    return controller_network(develop(genome), input_dim, output_dim)
