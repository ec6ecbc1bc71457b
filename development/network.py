"""The developed network as plain arrays, and the controller graph read off it (spec section 3)."""

from __future__ import annotations

import json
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

    def to_json(self) -> str:
        """``json.dumps(self.to_record())``, the same text, about 2x faster: kernels write
        the lists' text, the edge list's from each distinct weight's text (a developed
        network has some 2.5 edges per weight; a float's text is most of the time),
        instead of building and encoding lists of Python numbers."""
        ids = self.neuron_ids
        source, target = ids[self.pre], ids[self.post]
        weight = np.asarray(self.weight, dtype=np.float64)
        if not _pairs_ascending(source, target):  # developed networks are
            order = np.lexsort((weight, target, source))
            source, target, weight = source[order], target[order], weight[order]
        # distinct by bits, not by value: -0.0 and 0.0 have different texts
        distinct, which = _distinct(np.ascontiguousarray(weight).view(np.int64))
        values = distinct.view(np.float64)
        if np.isfinite(values).all():  # json's text of a finite float is its repr
            texts = ",".join(map(float.__repr__, values.tolist()))
        else:  # NaN, Infinity
            texts = ",".join(map(json.dumps, values.tolist()))
        blob = np.frombuffer(texts.encode("ascii"), dtype=np.uint8)
        fields = {
            "n_neurons": str(self.n_neurons),
            "n_edges": str(self.n_edges),
            "neuron_ids": _int_list_json(ids),
            "edges": _ascii(_edge_list_text(source, target, which, blob, distinct.size)),
            "diameter": str(self.diameter),
            "thinking_steps": str(self.thinking_steps),
            "input_ids": _int_list_json(ids[self.inputs]),
            "output_ids": _int_list_json(ids[self.outputs]),
        } | ({} if self.dominant is None else {"dominant": _int_list_json(self.dominant)})
        return "{" + ", ".join(f'"{key}": {text}' for key, text in fields.items()) + "}"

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


@njit(cache=True)
def _pairs_ascending(source, target):
    """Whether the (source, target) pairs are strictly ascending (so already in
    ``Network.edges``'s order, whatever the weights)."""
    for e in range(1, source.size):
        if source[e - 1] > source[e] or (source[e - 1] == source[e] and target[e - 1] >= target[e]):
            return False
    return True


def _ascii(text: np.ndarray) -> str:
    return text.tobytes().decode("ascii")


def _int_list_json(values: np.ndarray) -> str:
    """json.dumps of the ints ``values`` as a list."""
    return _ascii(_int_list_text(np.ascontiguousarray(values, dtype=np.int64)))


@njit(cache=True)
def _distinct(values):
    """(the distinct values ascending, each value's index among them)."""
    order = np.argsort(values)
    distinct = np.empty_like(values)
    which = np.empty(values.size, dtype=np.int64)
    m = -1
    for i in order:
        if m < 0 or values[i] != distinct[m]:
            m += 1
            distinct[m] = values[i]
        which[i] = m
    return distinct[: m + 1], which


@njit(inline="always", cache=True)
def _write_decimal(out, m, value):
    """Write the int ``value`` in decimal at ``out[m:]``; returns the end."""
    if value < 0:
        out[m] = 45  # '-'
        m += 1
    v = np.uint64(-value) if value < 0 else np.uint64(value)  # -2^63 too
    digits = 1
    rest = v // np.uint64(10)
    while rest:
        digits += 1
        rest //= np.uint64(10)
    for k in range(m + digits - 1, m - 1, -1):
        out[k] = 48 + v % np.uint64(10)
        v //= np.uint64(10)
    return m + digits


@njit(cache=True)
def _int_list_text(values):
    """ASCII of ``[a, b, ...]`` as json.dumps writes the ints ``values``."""
    out = np.empty(2 + values.size * 22, np.uint8)
    out[0] = 91  # '['
    m = 1
    for i in range(values.size):
        if i:
            out[m], out[m + 1] = 44, 32  # ', '
            m += 2
        m = _write_decimal(out, m, values[i])
    out[m] = 93  # ']'
    return out[: m + 1]


@njit(cache=True)
def _edge_list_text(source, target, which, texts, n_texts):
    """ASCII of ``[[s, t, w], ...]`` as json.dumps writes it, edge e's weight text being
    text ``which[e]`` of ``texts`` (``n_texts`` texts joined by commas)."""
    starts = np.empty(n_texts + 1, dtype=np.int64)
    starts[0] = 0
    i = 1
    for c in range(texts.size):
        if texts[c] == 44:  # ','
            starts[i] = c + 1
            i += 1
    starts[n_texts] = texts.size + 1
    longest = 0
    for i in range(n_texts):
        longest = max(longest, starts[i + 1] - 1 - starts[i])
    out = np.empty(2 + source.size * (2 + 1 + 20 + 2 + 20 + 2 + longest + 1), np.uint8)
    out[0] = 91  # '['
    m = 1
    for e in range(source.size):
        if e:
            out[m], out[m + 1] = 44, 32  # ', '
            m += 2
        out[m] = 91
        m = _write_decimal(out, m + 1, source[e])
        out[m], out[m + 1] = 44, 32
        m = _write_decimal(out, m + 2, target[e])
        out[m], out[m + 1] = 44, 32
        m += 2
        for c in range(starts[which[e]], starts[which[e] + 1] - 1):
            out[m] = texts[c]
            m += 1
        out[m] = 93  # ']'
        m += 1
    out[m] = 93
    return out[: m + 1]


def hop_diameter(n: int, pre: np.ndarray, post: np.ndarray) -> int:
    """Longest finite shortest-path length (in edges) over ordered pairs; 0 with no edges.
    (A breadth-first search from every neuron, 64 at a time; scipy's csgraph gives the
    same, but costs 0.3 s of import in every command.)"""
    return int(_hop_diameter(n, np.asarray(pre, dtype=np.int64), np.asarray(post, dtype=np.int64)))


@njit(cache=True)
def _hop_diameter(n, pre, post):
    """``hop_diameter``: the edges as CSR adjacency (a stable counting sort by ``pre``),
    then ``_bfs_diameter``."""
    if pre.size == 0:
        return 0
    starts = np.zeros(n + 1, dtype=np.int64)
    for e in range(pre.size):
        starts[pre[e] + 1] += 1
    for v in range(n):
        starts[v + 1] += starts[v]
    targets = np.empty(pre.size, dtype=np.int64)
    fill = starts[:-1].copy()
    for e in range(pre.size):
        targets[fill[pre[e]]] = post[e]
        fill[pre[e]] += 1
    return _bfs_diameter(n, starts, targets)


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


@njit(cache=True)
def _controller_arrays(ids, source, target, input_dim):
    """(pre, post, inputs, diameter, bad) of ``controller_network``; bad: 0, or 1 (2) if
    an edge's source (target) is not one of ``ids`` (ascending)."""
    n = ids.size
    ends = []
    bad = 0
    for which, c in ((1, source), (2, target)):
        at = np.searchsorted(ids, c)  # the state index of each edge's end
        for e in range(c.size):
            if bad == 0 and (at[e] >= n or ids[at[e]] != c[e]):
                bad = which
        ends.append(at)
    pre, post = ends[0], ends[1]
    if bad:
        return pre, post, np.zeros(0, dtype=np.int64), 0, bad
    in_degree = np.zeros(n, dtype=np.int64)
    for e in range(post.size):
        in_degree[post[e]] += 1
    # smallest in-degree first, ties by ascending id (= ascending state index)
    inputs = np.argsort(in_degree, kind="mergesort")[:input_dim].copy()
    return pre, post, inputs, _hop_diameter(n, pre, post), 0


def controller_network(conn: Connections, input_dim: int, output_dim: int) -> Network:
    """Read the controller off developed connections (spec section 3)."""
    ids = np.asarray(conn.neuron_ids, dtype=np.int64)  # ascending
    n = ids.size
    pre, post, inputs, diameter, bad = _controller_arrays(
        ids, np.asarray(conn.source, dtype=np.int64), np.asarray(conn.target, dtype=np.int64),
        input_dim
    )  # fmt: skip
    if bad:
        raise KeyError(f"an edge's {('source', 'target')[bad - 1]} is not a neuron id")
    return Network(
        neuron_ids=ids,
        pre=pre,
        post=post,
        weight=np.asarray(conn.weight, dtype=np.float64),
        diameter=int(diameter),
        inputs=inputs,
        outputs=np.arange(max(n - output_dim, 0), n),
        positions=conn.positions,
    )
