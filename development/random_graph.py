"""The random-RNN control (spec section 6): random digraphs matched in size to a network."""

from __future__ import annotations

import numpy as np
from scipy.sparse import csr_matrix
from scipy.sparse.csgraph import connected_components

from .network import Connections

WEIGHT_RANGE = (0.01, 1.0)
MAX_TRIES = 10_000


def weakly_connected(n: int, source: np.ndarray, target: np.ndarray) -> bool:
    if n <= 1:
        return True
    graph = csr_matrix((np.ones(source.size), (source, target)), shape=(n, n))
    n_components, _ = connected_components(graph, directed=True, connection="weak")
    return n_components == 1


def random_connections(n_neurons: int, n_edges: int, rng: np.random.Generator) -> Connections:
    """N neurons (ids 1..N), E distinct edges without self-loops drawn uniformly without
    replacement, weights U(0.01, 1.0); redrawn until the graph is weakly connected."""
    possible = n_neurons * (n_neurons - 1)
    if not 0 <= n_edges <= possible:
        raise ValueError(f"{n_edges} edges do not fit {n_neurons} neurons without self-loops")
    if n_neurons > 1 and n_edges < n_neurons - 1:
        raise ValueError(f"{n_edges} edges cannot connect {n_neurons} neurons")
    for _ in range(MAX_TRIES):
        flat = rng.choice(possible, size=n_edges, replace=False)
        source, rest = np.divmod(flat, n_neurons - 1)
        target = rest + (rest >= source)  # skip the diagonal
        if weakly_connected(n_neurons, source, target):
            break
    else:
        raise RuntimeError(
            f"no weakly connected graph with N={n_neurons}, E={n_edges} in {MAX_TRIES} draws"
        )
    weight = rng.uniform(*WEIGHT_RANGE, size=n_edges)
    order = np.lexsort((target, source))
    ids = np.arange(1, n_neurons + 1, dtype=np.int64)
    return Connections(
        neuron_ids=ids,
        positions=np.zeros((n_neurons, 2), dtype=np.int64),
        source=ids[source[order]],
        target=ids[target[order]],
        weight=weight[order],
    )
