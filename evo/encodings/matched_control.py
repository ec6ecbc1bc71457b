"""The matched random-RNN control (EXTENSIONS.md E4), beside the published uniform one.

Per source network: the same neuron and edge counts; neurons at distinct random cells of
the same grid; edges drawn without replacement among all ordered pairs of those neurons
(self-pairs included, as MorphoNAS has self-loops), each pair with probability
proportional to the pool's empirical frequency of its length; each weight drawn
uniformly from the pool's weights of edges of that length. Length = the plain Euclidean
grid distance between the endpoints (not wrapped, as in development), keyed exactly by
its square dx^2 + dy^2. "The pool" is the set of source networks (the pool's competent
networks) whose edges give the empirical distributions. No connectivity condition is
imposed (E4 asks for none). Ids are 1..N in ascending cell order; inputs and outputs by
MORPHONAS.md section 3.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ...development.network import Connections, Network

MAX_TRIES = 1000


@dataclass(frozen=True)
class LengthDistribution:
    """Empirical edge lengths (as squared grid distances) and the weights at each."""

    length_sq: tuple[int, ...]  # distinct squared lengths, ascending
    counts: tuple[int, ...]
    weights: tuple[tuple[float, ...], ...]  # per length: the pool's weights of that length

    def to_dict(self) -> dict:
        return {
            "length_sq": list(self.length_sq),
            "counts": list(self.counts),
            "weights": [list(w) for w in self.weights],
        }

    @classmethod
    def from_dict(cls, d: dict) -> LengthDistribution:
        return cls(tuple(d["length_sq"]), tuple(d["counts"]), tuple(map(tuple, d["weights"])))


def edge_lengths_sq(net: Network) -> np.ndarray:
    if net.positions is None:
        raise ValueError("the network has no grid positions")
    pos = np.asarray(net.positions, dtype=np.int64)
    d = pos[net.pre] - pos[net.post]
    return (d**2).sum(axis=1)


def length_distribution(networks: list[Network]) -> LengthDistribution:
    lengths = np.concatenate([edge_lengths_sq(n) for n in networks] or [np.zeros(0, np.int64)])
    weights = np.concatenate([n.weight for n in networks] or [np.zeros(0)])
    if lengths.size == 0:
        raise ValueError("the source networks have no edges to take lengths from")
    keys = np.unique(lengths)
    return LengthDistribution(
        tuple(int(k) for k in keys),
        tuple(int((lengths == k).sum()) for k in keys),
        tuple(tuple(float(w) for w in weights[lengths == k]) for k in keys),
    )


def matched_connections(
    n_neurons: int,
    n_edges: int,
    size_x: int,
    size_y: int,
    dist: LengthDistribution,
    rng: np.random.Generator,
) -> Connections:
    if n_neurons > size_x * size_y:
        raise ValueError(f"{n_neurons} neurons do not fit a {size_x}x{size_y} grid")
    if n_edges > n_neurons * n_neurons:
        raise ValueError(f"{n_edges} edges do not fit {n_neurons} neurons")
    prob_of = dict(zip(dist.length_sq, np.asarray(dist.counts) / sum(dist.counts), strict=True))
    index_of = {k: i for i, k in enumerate(dist.length_sq)}
    for _ in range(MAX_TRIES):
        cells = np.sort(rng.choice(size_x * size_y, size=n_neurons, replace=False))
        pos = np.stack(np.divmod(cells, size_y), axis=1)
        a, b = np.divmod(np.arange(n_neurons * n_neurons), n_neurons)
        lsq = ((pos[a] - pos[b]) ** 2).sum(axis=1)
        p = np.array([prob_of.get(int(v), 0.0) for v in lsq])
        if np.count_nonzero(p) >= n_edges:
            break
    else:
        raise RuntimeError(
            f"no placement of {n_neurons} neurons has {n_edges} pairs at pool edge lengths "
            f"in {MAX_TRIES} draws"
        )
    chosen = rng.choice(p.size, size=n_edges, replace=False, p=p / p.sum())
    chosen.sort()
    weight = np.array(
        [
            dist.weights[index_of[int(lsq[c])]][
                rng.integers(len(dist.weights[index_of[int(lsq[c])]]))
            ]
            for c in chosen
        ]
    )
    ids = np.arange(1, n_neurons + 1, dtype=np.int64)
    return Connections(
        neuron_ids=ids,
        positions=pos,
        source=ids[a[chosen]],
        target=ids[b[chosen]],
        weight=weight,
    )
