"""Genome -> the project's :class:`Network` for each encoding (EXTENSIONS.md E3).

* NEAT: neat-python's own input pins and output nodes are the controller's inputs and
  outputs. Ids: input pin ``-k`` (observation k - 1) -> id k, then hidden nodes by
  ascending NEAT key, then output node ``j`` (action j) -> the largest ids in order, so the
  record reads like a MorphoNAS one (outputs = the largest ids, ascending). Disabled
  connections are not expressed. Every node of the genome is a neuron.
* HyperNEAT: a neat-python CPPN queried on every ordered pair of the task's MorphoNAS
  grid (cell (i, j) has id ``i * size_y + j + 1`` and coordinates in [-1, 1]^2); an edge
  is expressed where |w| > 0.2 with weight w; cells with no edge are dropped, inputs and
  outputs by MORPHONAS.md section 3.
* direct: a fixed topology (the run's) whose weights are the genome; inputs and outputs
  by section 3.

Everything here is plain data in, :class:`Network` out, so workers need nothing else.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from ...development.network import Connections, Network, controller_network, hop_diameter

EXPRESSION_THRESHOLD = 0.2  # E3: an edge is expressed where |CPPN output| > 0.2


def network_from_graph(
    neuron_ids,
    source_ids,
    target_ids,
    weights,
    input_ids,
    output_ids,
    positions: np.ndarray | None = None,
) -> Network:
    """A Network with explicitly given input and output neurons (ids ascending)."""
    ids = np.asarray(neuron_ids, dtype=np.int64)
    if ids.size and np.any(np.diff(ids) <= 0):
        raise ValueError("neuron ids must be strictly ascending")
    index = {int(c): i for i, c in enumerate(ids)}
    src = np.asarray(source_ids, dtype=np.int64)
    dst = np.asarray(target_ids, dtype=np.int64)
    w = np.asarray(weights, dtype=np.float64)
    order = np.lexsort((dst, src))
    src, dst, w = src[order], dst[order], w[order]
    pre = np.array([index[int(s)] for s in src], dtype=np.int64)
    post = np.array([index[int(t)] for t in dst], dtype=np.int64)
    n = ids.size
    return Network(
        neuron_ids=ids,
        pre=pre,
        post=post,
        weight=w,
        diameter=hop_diameter(n, pre, post),
        inputs=np.array([index[int(i)] for i in input_ids], dtype=np.int64),
        outputs=np.array([index[int(o)] for o in output_ids], dtype=np.int64),
        positions=positions,
    )


def network_from_record(record: dict[str, Any], input_dim: int, output_dim: int) -> Network:
    """Rebuild a record; its ``input_ids`` / ``output_ids`` are kept when present (NEAT),
    otherwise they follow MORPHONAS.md section 3 (MorphoNAS, HyperNEAT, direct)."""
    if record.get("input_ids") is None or record.get("output_ids") is None:
        return Network.from_record(record, input_dim, output_dim)
    edges = record["edges"]
    return network_from_graph(
        record["neuron_ids"],
        [e[0] for e in edges],
        [e[1] for e in edges],
        [e[2] for e in edges],
        record["input_ids"],
        record["output_ids"],
    )


# -- NEAT ---------------------------------------------------------------------------------
def neat_network(genome: dict[str, Any], num_inputs: int, num_outputs: int) -> Network:
    """The controller of a neat-python genome given as a dict (see ``neat.genome_to_dict``):
    ``{"nodes": [[key, attrs], ...], "connections": [[in, out, attrs], ...]}``."""
    node_keys = {int(k) for k, _ in genome["nodes"]}
    outputs = list(range(num_outputs))
    missing = [k for k in outputs if k not in node_keys]
    if missing:
        raise ValueError(f"NEAT genome lacks output node(s) {missing}")
    hidden = sorted(k for k in node_keys if k >= num_outputs)
    inputs = [-k - 1 for k in range(num_inputs)]
    order = inputs + hidden + outputs
    id_of = {key: i + 1 for i, key in enumerate(order)}
    src, dst, w = [], [], []
    for a, b, attrs in genome["connections"]:
        if not attrs.get("enabled", True) or a not in id_of or b not in id_of:
            continue
        src.append(id_of[a])
        dst.append(id_of[b])
        w.append(float(attrs["weight"]))
    return network_from_graph(
        np.arange(1, len(order) + 1),
        src,
        dst,
        w,
        [id_of[k] for k in inputs],
        [id_of[k] for k in outputs],
    )


# -- HyperNEAT ----------------------------------------------------------------------------
def substrate(size_x: int, size_y: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(ids, grid positions, coordinates in [-1, 1]^2) of every cell, row-major."""
    i, j = np.meshgrid(np.arange(size_x), np.arange(size_y), indexing="ij")
    i, j = i.ravel(), j.ravel()
    ids = i * size_y + j + 1

    def scale(v, size):
        return np.zeros(v.shape) if size == 1 else -1.0 + 2.0 * v / (size - 1)

    coords = np.stack([scale(i, size_x), scale(j, size_y)], axis=1)
    return ids.astype(np.int64), np.stack([i, j], axis=1).astype(np.int64), coords


def _clip(z, lo, hi):
    return np.minimum(hi, np.maximum(lo, z))


# neat-python's activation functions (neat/activations.py), element-wise on arrays
ACTIVATIONS = {
    "sigmoid": lambda z: 1.0 / (1.0 + np.exp(-_clip(5.0 * z, -60.0, 60.0))),
    "tanh": lambda z: np.tanh(_clip(2.5 * z, -60.0, 60.0)),
    "sin": lambda z: np.sin(_clip(5.0 * z, -60.0, 60.0)),
    "gauss": lambda z: np.exp(-5.0 * _clip(z, -3.4, 3.4) ** 2),
    "relu": lambda z: np.where(z > 0.0, z, 0.0),
    "identity": lambda z: z,
    "clamped": lambda z: _clip(z, -1.0, 1.0),
    "abs": np.abs,
    "hat": lambda z: np.maximum(0.0, 1.0 - np.abs(z)),
    "square": lambda z: z**2,
    "cube": lambda z: z**3,
}
AGGREGATIONS = ("sum", "product", "max", "min", "mean")


def _aggregate(name: str, values: list[np.ndarray], n: int) -> np.ndarray:
    if not values:  # neat-python: sum([]) = 0, product([]) = 1, max/min/mean([]) = 0
        return np.ones(n) if name == "product" else np.zeros(n)
    if name in ("sum", "mean"):
        total = np.zeros(n)
        for v in values:  # in link order, as Python's sum
            total = total + v
        return total / len(values) if name == "mean" else total
    if name == "product":
        total = np.ones(n)
        for v in values:
            total = total * v
        return total
    return (np.maximum if name == "max" else np.minimum).reduce(values)


def cppn_plan(genome: dict[str, Any], num_inputs: int = 5, num_outputs: int = 1) -> dict:
    """The CPPN as plain data: neat-python's feed-forward evaluation order (as
    ``neat.nn.FeedForwardNetwork.create``), one ``[node, activation, aggregation, bias,
    response, [[from, weight], ...]]`` per evaluated node."""
    from neat.graphs import feed_forward_layers

    nodes = {int(k): attrs for k, attrs in genome["nodes"]}
    connections = [
        (int(a), int(b), float(attrs["weight"]))
        for a, b, attrs in genome["connections"]
        if attrs.get("enabled", True)
    ]
    keys = [(a, b) for a, b, _ in connections]
    input_keys = [-k - 1 for k in range(num_inputs)]
    output_keys = list(range(num_outputs))
    layers, required = feed_forward_layers(input_keys, output_keys, keys)
    usable = required | set(input_keys)
    evals = []
    for layer in layers:
        for node in layer:
            links = [[a, w] for a, b, w in connections if b == node and a in usable]
            ng = nodes[node]
            evals.append(
                [node, ng["activation"], ng["aggregation"], ng["bias"], ng["response"], links]
            )
    return {"inputs": input_keys, "outputs": output_keys, "evals": evals}


def run_cppn(plan: dict, inputs: np.ndarray) -> np.ndarray:
    """The CPPN's outputs (n, num_outputs) for rows of ``inputs`` (n, num_inputs); nodes
    that are never reached output 0, as in neat-python."""
    n = inputs.shape[0]
    values = {k: inputs[:, i] for i, k in enumerate(plan["inputs"])}
    for node, act, agg, bias, response, links in plan["evals"]:
        if act not in ACTIVATIONS:
            raise ValueError(f"CPPN activation {act!r} is not supported; use {list(ACTIVATIONS)}")
        if agg not in AGGREGATIONS:
            raise ValueError(f"CPPN aggregation {agg!r} is not supported; use {AGGREGATIONS}")
        s = _aggregate(agg, [values[a] * w for a, w in links], n)
        values[node] = ACTIVATIONS[act](bias + response * s)
    return np.stack([values.get(k, np.zeros(n)) for k in plan["outputs"]], axis=1)


def hyperneat_connections(
    plan: dict, size_x: int, size_y: int, threshold: float = EXPRESSION_THRESHOLD
) -> Connections:
    """The substrate's expressed edges: every ordered pair of cells (self-pairs too) is
    queried with (x1, y1, x2, y2, distance); |w| > threshold is an edge of weight w."""
    ids, grid, coords = substrate(size_x, size_y)
    n = ids.size
    a, b = np.divmod(np.arange(n * n), n)  # source a, target b
    p1, p2 = coords[a], coords[b]
    dist = np.sqrt(((p1 - p2) ** 2).sum(axis=1))
    query = np.column_stack([p1, p2, dist])
    w = run_cppn(plan, query)[:, 0]
    keep = np.abs(w) > threshold
    a, b, w = a[keep], b[keep], w[keep]
    cells = np.unique(np.concatenate([a, b]))
    return Connections(
        neuron_ids=ids[cells],
        positions=grid[cells],
        source=ids[a],
        target=ids[b],
        weight=w,
    )


def hyperneat_network(
    plan: dict, size_x: int, size_y: int, input_dim: int, output_dim: int,
    threshold: float = EXPRESSION_THRESHOLD,
) -> Network:  # fmt: skip
    return controller_network(
        hyperneat_connections(plan, size_x, size_y, threshold), input_dim, output_dim
    )


# -- direct -------------------------------------------------------------------------------
def direct_topology(n_neurons: int, density: float, seed: int) -> tuple[np.ndarray, np.ndarray]:
    """The fixed (source, target) ids of a direct-encoding run: round(density x N (N - 1))
    distinct ordered pairs without self-loops, drawn from ``default_rng(seed)``, sorted."""
    if n_neurons < 2:
        raise ValueError(f"direct.neurons must be >= 2, got {n_neurons}")
    if not 0.0 < density <= 1.0:
        raise ValueError(f"direct.density must be in (0, 1], got {density}")
    possible = n_neurons * (n_neurons - 1)
    n_edges = max(1, round(density * possible))
    flat = np.sort(np.random.default_rng(seed).choice(possible, size=n_edges, replace=False))
    source, rest = np.divmod(flat, n_neurons - 1)
    target = rest + (rest >= source)
    return source + 1, target + 1


def direct_network(
    n_neurons: int, source, target, weights, input_dim: int, output_dim: int
) -> Network:
    conn = Connections(
        neuron_ids=np.arange(1, n_neurons + 1, dtype=np.int64),
        positions=np.zeros((n_neurons, 2), dtype=np.int64),
        source=np.asarray(source, dtype=np.int64),
        target=np.asarray(target, dtype=np.int64),
        weight=np.asarray(weights, dtype=np.float64),
    )
    return controller_network(conn, input_dim, output_dim)


def job_network(job: dict[str, Any], input_dim: int, output_dim: int) -> Network:
    """The network of one fitness job (plain dict): a ``network`` record, a ``cppn`` plan
    with its ``substrate`` [size_x, size_y], or ``direct`` {neurons, source, target} with
    ``weights``."""
    if "network" in job:
        return network_from_record(job["network"], input_dim, output_dim)
    if "cppn" in job:
        sx, sy = job["substrate"]
        return hyperneat_network(
            job["cppn"], sx, sy, input_dim, output_dim,
            job.get("threshold", EXPRESSION_THRESHOLD),
        )  # fmt: skip
    if "direct" in job:
        d = job["direct"]
        return direct_network(
            d["neurons"], d["source"], d["target"], job["weights"], input_dim, output_dim
        )
    raise ValueError(f"a fitness job needs network, cppn or direct; got {sorted(job)}")
