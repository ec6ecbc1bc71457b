"""The developed network as plain arrays, and the controller graph read off it (spec section 3)."""

from __future__ import annotations

from dataclasses import dataclass, replace
from typing import Any

import numpy as np

from .._jit import njit


@dataclass(frozen=True, eq=False)
class Connections:
    """What development produces: neurons (ids ascending, grid positions) and weighted edges.

    Edges are sorted by (source, target); ids are MorphoNAS cell ids (1-based).
    """

    neuron_ids: np.ndarray
    positions: np.ndarray
    source: np.ndarray
    target: np.ndarray
    weight: np.ndarray

    @property
    def n_neurons(self) -> int:
        return int(self.neuron_ids.size)

    @property
    def n_edges(self) -> int:
        return int(self.source.size)


@dataclass(frozen=True, eq=False)
class Network:
    """A controller: N neurons (state index = rank of id), E edges pre -> post, I/O indices."""

    neuron_ids: np.ndarray  # (N,) ascending cell ids
    pre: np.ndarray  # (E,) state index of each edge's source
    post: np.ndarray  # (E,) state index of each edge's target
    weight: np.ndarray  # (E,) float64 developed weight
    diameter: int
    inputs: np.ndarray  # state indices written with the observation
    outputs: np.ndarray  # state indices read for the action (ascending id)
    positions: np.ndarray | None = None
    dominant: np.ndarray | None = None  # each neuron's dominant morphogen (development.dominant)

    @property
    def n_neurons(self) -> int:
        return int(self.neuron_ids.size)

    @property
    def n_edges(self) -> int:
        return int(self.pre.size)

    @property
    def thinking_steps(self) -> int:
        return self.diameter + 2

    @property
    def input_ids(self) -> list[int]:
        return self.neuron_ids[self.inputs].tolist()

    @property
    def output_ids(self) -> list[int]:
        return self.neuron_ids[self.outputs].tolist()

    def edges(self) -> list[list[Any]]:
        """[source_id, target_id, weight] sorted, as the reference lists them."""
        ids = self.neuron_ids
        source, target = ids[self.pre], ids[self.post]
        order = np.lexsort((self.weight, target, source))  # as sorted() orders the triples
        columns = (source[order].tolist(), target[order].tolist(), self.weight[order].tolist())
        return list(map(list, zip(*columns, strict=True)))

    def to_record(self) -> dict[str, Any]:
        """The JSON record of ``morphoplast develop`` (the golden data's network fields)."""
        return {
            "n_neurons": self.n_neurons,
            "n_edges": self.n_edges,
            "neuron_ids": self.neuron_ids.tolist(),
            "edges": self.edges(),
            "diameter": self.diameter,
            "thinking_steps": self.thinking_steps,
            "input_ids": self.input_ids,
            "output_ids": self.output_ids,
        } | ({} if self.dominant is None else {"dominant": self.dominant.tolist()})

    @classmethod
    def from_record(cls, record: dict[str, Any], input_dim: int, output_dim: int) -> Network:
        """Rebuild from a ``develop`` record (or golden line): ids and edges are enough;
        a record's ``dominant`` (one morphogen index per neuron, id order) is kept."""
        ids = np.asarray(record["neuron_ids"], dtype=np.int64)
        edges = record["edges"]
        conn = Connections(
            neuron_ids=ids,
            positions=np.zeros((ids.size, 2), dtype=np.int64),
            source=np.array([e[0] for e in edges], dtype=np.int64),
            target=np.array([e[1] for e in edges], dtype=np.int64),
            weight=np.array([e[2] for e in edges], dtype=np.float64),
        )
        net = controller_network(conn, input_dim, output_dim)
        return net if record.get("dominant") is None else net.with_dominant(record["dominant"])

    def with_dominant(self, dominant) -> Network:
        """This network carrying ``dominant``: one morphogen index per neuron, state order."""
        values = np.asarray(dominant, dtype=np.int64)
        if values.shape != (self.n_neurons,) or (values < 0).any():
            raise ValueError(
                f"'dominant' must list one morphogen index >= 0 per neuron ({self.n_neurons}), "
                f"got {dominant!r:.80}"
            )
        return replace(self, dominant=values)


def hop_diameter(n: int, pre: np.ndarray, post: np.ndarray) -> int:
    """Longest finite shortest-path length (in edges) over ordered pairs; 0 with no edges.
    (A breadth-first search from every neuron, 64 at a time; scipy's csgraph gives the
    same, but costs 0.3 s of import in every command.)"""
    if pre.size == 0:
        return 0
    pre = np.asarray(pre, dtype=np.int64)
    post = np.asarray(post, dtype=np.int64)
    order = np.argsort(pre, kind="stable")
    starts = np.searchsorted(pre[order], np.arange(n + 1))
    return int(_bfs_diameter(n, starts, post[order]))


@njit(cache=True)
def _bfs_diameter(n, starts, targets):
    """max over sources of the BFS depth (CSR adjacency: targets[starts[i]:starts[i+1]]).
    The BFSs of 64 sources run at once, one bit each: ``reached[v]`` holds the sources
    that have reached v, ``frontier[v]`` those that reached it at the current depth; the
    deepest depth at which any source reaches a new neuron is the diameter."""
    reached = np.zeros(n, dtype=np.uint64)
    frontier = np.zeros(n, dtype=np.uint64)
    arrived = np.zeros(n, dtype=np.uint64)
    longest = 0
    for first in range(0, n, 64):
        reached[:] = 0
        frontier[:] = 0
        for j in range(min(64, n - first)):
            bit = np.uint64(1) << np.uint64(j)
            reached[first + j] = bit
            frontier[first + j] = bit
        depth = 0
        while True:
            arrived[:] = 0
            for v in range(n):
                bits = frontier[v]
                if bits:
                    for k in range(starts[v], starts[v + 1]):
                        arrived[targets[k]] |= bits
            any_new = False
            for v in range(n):
                new = arrived[v] & ~reached[v]
                reached[v] |= new
                frontier[v] = new
                any_new = any_new or new != 0
            if not any_new:
                break
            depth += 1
        longest = max(longest, depth)
    return longest


def controller_network(conn: Connections, input_dim: int, output_dim: int) -> Network:
    """Read the controller off developed connections (spec section 3)."""
    ids = np.asarray(conn.neuron_ids, dtype=np.int64)  # ascending
    n = ids.size
    ends = []
    for name, c in (("source", conn.source), ("target", conn.target)):
        c = np.asarray(c, dtype=np.int64)
        at = np.searchsorted(ids, c)  # the state index of each edge's end
        if c.size and (n == 0 or not np.array_equal(ids[np.minimum(at, n - 1)], c)):
            raise KeyError(f"an edge's {name} is not a neuron id")
        ends.append(at)
    pre, post = ends
    in_degree = np.bincount(post, minlength=n)
    # smallest in-degree first, ties by ascending id (= ascending state index)
    inputs = np.lexsort((np.arange(n), in_degree))[:input_dim]
    outputs = np.arange(max(n - output_dim, 0), n)
    return Network(
        neuron_ids=ids,
        pre=pre,
        post=post,
        weight=np.asarray(conn.weight, dtype=np.float64),
        diameter=hop_diameter(n, pre, post),
        inputs=inputs.astype(np.int64),
        outputs=outputs.astype(np.int64),
        positions=conn.positions,
    )
