"""Development: every golden network, compiled engine vs plain reference, snapshots."""

import numpy as np
import pytest
from golden import load_golden
from morphoplast.development import Genome, develop, develop_snapshots, grow_network
from morphoplast.development import grow as G
from morphoplast.development.grow import _ARRAY_FIELDS, GridState, convolve_wrap, grown_state
from morphoplast.development.network import Network
from morphoplast.development.reference import develop_reference, morphogen_roles
from scipy.signal import convolve2d

TASK_DIMS = {"cartpole": (4, 2), "acrobot": (6, 3), "acrobot_ns": (6, 3)}


def assert_network_matches(record: dict, net: Network) -> None:
    got = net.to_record()
    fields = ["n_neurons", "n_edges", "neuron_ids"]
    if record["n_neurons"] > 1:  # golden individuals with no network omit the rest
        fields += ["diameter", "thinking_steps", "input_ids", "output_ids"]
    for field in fields:
        assert got[field] == record[field], field
    want = np.array(record["edges"], dtype=float).reshape(-1, 3)
    have = np.array(got["edges"], dtype=float).reshape(-1, 3)
    assert (have[:, :2] == want[:, :2]).all(), "edge set"
    assert np.abs(have[:, 2] - want[:, 2]).max(initial=0.0) <= 1e-12, "weights"


def test_every_golden_cartpole_network():
    for r in load_golden("cartpole_networks"):
        assert_network_matches(r, grow_network(Genome.from_dict(r["genome"]), 4, 2))


def test_every_golden_acrobot_network():
    for r in load_golden("acrobot_networks"):
        assert_network_matches(r, grow_network(Genome.from_dict(r["genome"]), 6, 3))


def test_every_golden_ga_individual():
    """4 and 5 morphogens, non-square grids, evolved step counts."""
    records = load_golden("ga_individuals")
    assert {r["genome"]["num_morphogens"] for r in records} >= {3, 4}
    assert any(r["genome"]["size_x"] != r["genome"]["size_y"] for r in records)
    for r in records:
        dims = TASK_DIMS[r["task"]]
        assert_network_matches(r, grow_network(Genome.from_dict(r["genome"]), *dims))


@pytest.mark.parametrize(
    "record",
    [*load_golden("cartpole_networks")[:12:3], *load_golden("ga_individuals")[:12:4]],
    ids=lambda r: str(r.get("network_id", r.get("run_seed"))),
)
def test_plain_reference_matches_compiled_engine(record):
    g = Genome.from_dict(record["genome"])
    a, b = develop_reference(g), develop(g)
    assert (a.neuron_ids == b.neuron_ids).all()
    assert (a.positions == b.positions).all()
    assert (a.source == b.source).all() and (a.target == b.target).all()
    assert (a.weight == b.weight).all()  # bit for bit: the same float64 operations


@pytest.mark.parametrize("shape", [(1, 1), (1, 5), (2, 2), (3, 7), (10, 10), (13, 4)])
def test_convolution_equals_scipy_wrap(shape):
    rng = np.random.default_rng(sum(shape))
    for _ in range(5):
        field = rng.random(shape)
        kernel = rng.random((3, 3))
        kernel /= kernel.sum()
        out = np.empty(shape)
        convolve_wrap(field, kernel, out)
        assert (out == convolve2d(field, kernel, mode="same", boundary="wrap")).all()


def test_snapshots_follow_development():
    g = Genome.from_dict(load_golden("cartpole_networks")[0]["genome"])
    conn, snaps = develop_snapshots(g, [2, 10, g.max_growth_steps])
    assert [s.step for s in snaps] == [2, 10, 200]
    assert snaps[0].neuron_ids().size <= snaps[1].neuron_ids().size <= conn.n_neurons
    assert (snaps[-1].neuron_ids() == conn.neuron_ids).all()
    assert snaps[0].morphogens.shape == (3, 10, 10)
    assert not np.array_equal(snaps[0].morphogens, snaps[1].morphogens)
    final = develop(g)
    assert (final.source == conn.source).all() and (final.weight == conn.weight).all()


def _every_kernel_every_step(genome: Genome) -> tuple[GridState, int | None]:
    """Development with every kernel run at every step (no step skipped), and the first
    step after which the morphogens and cells stay as they are (None: never)."""
    g, state, first = genome, GridState.start(genome), None
    div, dif, guide, conn, wgt = morphogen_roles(g.num_morphogens)
    M = state.morphogens
    scratch, mark = np.empty(M.shape[1:]), np.full(M.shape[1:], -1, dtype=np.int64)
    chosen = np.empty((M.shape[1] * M.shape[2], 2), dtype=np.int64)
    for t in range(1, g.max_growth_steps + 1):
        before = [a.copy() for a in (M, state.progenitor, state.neuron)]
        G.secrete(M, state.progenitor, state.neuron, g.progenitor_secretion_rates,
                  g.neuron_secretion_rates)  # fmt: skip
        G.inhibit(M, g.inhibition_matrix)
        G.diffuse(M, g.diffusion_patterns, g.diffusion_rate, scratch)
        G.divide(M[div], g.division_threshold, state.progenitor, state.neuron, state.position,
                 state.counters, chosen)  # fmt: skip
        G.differentiate(M[dif], g.cell_differentiation_threshold, state.progenitor,
                        state.neuron, state.axon, state.axon_len)  # fmt: skip
        state.event_source, state.event_target, state.event_weight = G.with_event_room(
            state.event_source, state.event_target, state.event_weight, state.counters[1],
            state.counters[0],
        )  # fmt: skip
        G.grow_axons(M[guide], M[conn], M[wgt], g.axon_growth_threshold,
                     g.axon_connect_threshold, state.neuron, state.position, state.axon,
                     state.axon_len, state.counters, state.event_source, state.event_target,
                     state.event_weight, mark)  # fmt: skip
        after = (M, state.progenitor, state.neuron)
        same = all(G.same_bits(a, b) for a, b in zip(before, after, strict=True))
        first = (first or t) if same else None
    state.step = g.max_growth_steps
    return state, first


def test_after_the_fixed_point_only_axons_grow_to_the_same_states():
    """Once a step leaves morphogens and cells as they were, ``advance`` grows only the
    axons, and those by periods: the whole grid state after all the steps (axons, events
    and counters included) is bit for bit the one of running every kernel at every step."""
    genomes = [Genome.from_dict(r["genome"]) for r in load_golden("cartpole_networks")[:40]]
    genomes += [Genome.from_dict(r["genome"]) for r in load_golden("ga_individuals")[:10]]
    skipped = 0
    for genome in genomes:
        want, first = _every_kernel_every_step(genome)
        skipped += first is not None and first < 100
        got = grown_state(genome)
        assert got.step == want.step and got.n_events == want.n_events
        for name in _ARRAY_FIELDS:
            a, b = getattr(got, name), getattr(want, name)
            k = want.n_events if name.startswith("event_") else b.size
            assert np.array_equal(
                a.reshape(-1)[:k].view(np.uint8), b.reshape(-1)[:k].view(np.uint8)
            ), name
    assert skipped >= 10  # most of these genomes do reach the fixed point early


def test_tiny_grids_develop_without_error():
    from morphoplast.development import random_genome

    for sx, sy in [(1, 1), (1, 3), (2, 2)]:
        g = random_genome(4, size_x=sx, size_y=sy, max_growth_steps=30)
        a, b = develop_reference(g), develop(g)
        assert (a.neuron_ids == b.neuron_ids).all() and (a.weight == b.weight).all()
        assert a.n_neurons <= sx * sy


def test_hop_diameter_equals_scipys_shortest_paths():
    """The BFS diameter (no scipy import in the commands) against csgraph's unweighted
    Dijkstra on random directed graphs with self-loops, repeats and unreachable pairs, of
    up to 300 neurons."""
    from morphoplast.development.network import hop_diameter
    from scipy.sparse import csr_matrix
    from scipy.sparse.csgraph import shortest_path

    rng = np.random.default_rng(0)
    for i in range(2000):
        n = int(rng.integers(1, 60 if i % 2 else 300))  # one or several 64-source batches
        pre, post = rng.integers(0, n, (2, int(rng.integers(0, 3 * n))))
        if pre.size == 0:
            assert hop_diameter(n, pre, post) == 0
            continue
        graph = csr_matrix((np.ones(pre.size), (pre, post)), shape=(n, n))
        dist = shortest_path(graph, method="D", directed=True, unweighted=True)
        assert hop_diameter(n, pre, post) == int(dist[np.isfinite(dist)].max())


def test_controller_network_refuses_an_edge_end_that_is_not_a_neuron():
    """Edge ends map to state indices by their id; an id that is no neuron is an error,
    not a silent neighbour's index."""
    from morphoplast.development.network import Connections, controller_network

    ids = np.array([3, 7, 9])
    good = Connections(ids, np.zeros((3, 2), np.int64), np.array([3, 9]), np.array([7, 3]),
                       np.array([0.5, 0.25]))  # fmt: skip
    net = controller_network(good, 1, 1)
    assert net.pre.tolist() == [0, 2] and net.post.tolist() == [1, 0]
    for source, target in (([3, 8], [7, 3]), ([3, 9], [7, 10])):
        bad = Connections(ids, np.zeros((3, 2), np.int64), np.array(source), np.array(target),
                          np.array([0.5, 0.25]))  # fmt: skip
        with pytest.raises(KeyError, match="not a neuron id"):
            controller_network(bad, 1, 1)


def test_last_event_of_each_pair_equals_its_numpy_version():
    """The kernel against np.unique: random event streams with many repeats, one id, no
    events; its pair table (few ids for the events) and its counting sorts (many)."""
    from morphoplast.development.grow import (
        last_event_of_each_pair,
        last_event_of_each_pair_numpy,
    )

    rng = np.random.default_rng(17)
    cases = [(2, 0), (2, 5), (5, 40), (30, 2000), (401, 30000), (3000, 500), (900, 200_000)]
    for n_ids, k in cases:
        source = rng.integers(1, n_ids, k)
        target = rng.integers(1, n_ids, k)
        got = last_event_of_each_pair(source, target, n_ids)
        want = last_event_of_each_pair_numpy(source, target, n_ids)
        assert got.tolist() == want.tolist()
        if k:  # each kept event is its pair's last, and every pair is kept once
            pairs = set(zip(source.tolist(), target.tolist(), strict=True))
            assert len(got) == len(pairs)


def test_network_json_is_json_dumps_of_its_record():
    """``Network.to_json`` writes the edge list itself: the same text as json.dumps of
    ``to_record`` on the golden networks (as ``develop`` grows them, dominant morphogens
    included) and on edge lists that development never makes: unsorted pairs, repeated
    pairs with other weights, negative, +-0, subnormal, NaN and infinite weights, negative
    and huge ids, no edges."""
    import json

    from morphoplast.development.dominant import develop_with_dominant

    for name, dims in (("cartpole_networks", (4, 2)), ("acrobot_networks", (6, 3))):
        for record in load_golden(name)[:60]:
            net = develop_with_dominant(Genome.from_dict(record["genome"]), *dims)
            assert net.to_json() == json.dumps(net.to_record())
    rng = np.random.default_rng(5)
    specials = [0.0, -0.0, 5e-324, -1.5, np.nan, np.inf, -np.inf, 0.1, 1e300, 2.0**-1074]
    for case in range(300):
        n = int(rng.integers(1, 12))
        ids = np.sort(rng.choice([-(2**62), -7, 0, 1, 2, 10**6, 2**62, *range(3, 40)], n,
                                 replace=False))  # fmt: skip
        e = int(rng.integers(0, 3 * n)) if case else 0
        weight = rng.choice(specials, e) if case % 2 else rng.normal(size=e)
        net = Network(
            neuron_ids=ids.astype(np.int64),
            pre=rng.integers(0, n, e),
            post=rng.integers(0, n, e),
            weight=weight,
            diameter=int(rng.integers(0, 5)),
            inputs=np.arange(min(n, 2)),
            outputs=np.arange(n - 1, n),
        )
        assert net.to_json() == json.dumps(net.to_record()), case
