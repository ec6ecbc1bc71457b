"""The opt-in fast backend (``backend="fast"``, evaluation.controller.fast): not the
reference's bits, so held to measured agreement with the published reference's episodes,
and its kernel to its NumPy version within float32 tolerances."""

import numpy as np
import pytest
from golden import load_golden
from morphoplast.development import Genome, grow_network
from morphoplast.development.network import Network
from morphoplast.evaluation.controller import (
    LANES,
    aligned_zeros,
    fast_iteration,
    prepare_fast,
    rows_reaching,
    tanh_fast,
)
from morphoplast.evaluation.controller.fast import fast_iteration_numpy
from morphoplast.evaluation.evaluator import FAST_REVISION, Episodes, Points, evaluate, fast_form
from morphoplast.evo.fitness import FitnessTask
from numba import njit

F32 = np.float32


@njit(cache=True)
def _tanh_fast_all(x, out):
    for i in range(x.size):
        out[i] = tanh_fast(x[i])


def test_tanh_fast_is_within_a_few_ulps_of_tanh():
    x = np.concatenate([
        np.linspace(-12, 12, 400_001, dtype=F32),
        F32(10.0) ** -np.linspace(1, 40, 20_001, dtype=F32),
        [0.0, -0.0, 1e-45, 7.9053111, 7.906, 100.0, -100.0],
    ]).astype(F32)  # fmt: skip
    out = np.empty_like(x)
    _tanh_fast_all(x, out)
    exact = np.tanh(x.astype(np.float64))
    ulps = np.abs(out - exact) / np.spacing(np.abs(exact).astype(F32)).astype(np.float64)
    assert ulps.max() <= 8  # measured: 5.3 ulps near |x| = 3.7
    assert np.all(np.abs(out) <= 1) and np.all(np.sign(out) == np.sign(x))


def test_the_kernels_tanh_is_tanh_fast_bit_for_bit():
    """Self-loops of weight 1: each row's sum is its state, so the kernel's new states are
    its vector tanh of them, which must be the scalar ``tanh_fast``'s bits."""
    n = 64
    rng = np.random.default_rng(5)
    prog = prepare_fast(n, np.arange(n), np.arange(n))
    W = aligned_zeros((n + 1) * LANES, F32)
    W[: n * LANES] = 1.0
    X = aligned_zeros(n * LANES, F32)
    X[:] = (rng.standard_normal(n * LANES) * 10.0 ** rng.uniform(-6, 1, n * LANES)).astype(F32)
    X[: 2 * LANES] *= F32(1e-4)  # two rows tiny in every lane
    Y = aligned_zeros(n * LANES, F32)
    H = aligned_zeros(LANES, F32)
    fast_iteration(prog.ops, prog.meta, W, 0, X, 0, Y, 0, H, 0, False)
    want = np.empty_like(X)
    _tanh_fast_all(X, want)
    assert np.array_equal(Y.view(np.int32), want.view(np.int32))


def _random_network(rng, n, e):
    post = rng.integers(0, n, e)
    pre = rng.integers(0, n, e)
    keep = np.unique(post * n + pre, return_index=True)[1]  # one edge per (post, pre)
    return post[keep], pre[keep], rng.normal(0, 1.2, keep.size).astype(F32)


@pytest.mark.parametrize("n, e", [(7, 0), (30, 40), (100, 600), (60, 900)])
def test_fast_iteration_matches_its_numpy_version(n, e):
    """Every lane's new state (and, traced, its Hebbian trace) within float32 tolerance of
    the NumPy iteration; rows of every length (the unrolled cases and the loop)."""
    rng = np.random.default_rng(n + e)
    post, pre, w = _random_network(rng, n, e)
    prog = prepare_fast(n, post, pre)
    w_prog = w[prog.edge_order]
    k = int(prog.meta[1])
    W = aligned_zeros((k + 1) * LANES, F32)
    W[: k * LANES] = np.repeat(w_prog, LANES)
    X = aligned_zeros(n * LANES, F32)
    X[:] = rng.normal(0, 0.7, n * LANES).astype(F32)
    X[: LANES * 3] *= F32(1e-5)  # rows tiny in every lane: the polynomial skipped
    Y = aligned_zeros(n * LANES, F32)
    H = aligned_zeros(max(k, 1) * LANES, F32)
    H[:] = rng.normal(0, 1, H.size).astype(F32)
    h0 = H.copy()
    fast_iteration(prog.ops, prog.meta, W, 0, X, 0, Y, 0, H, 0, True)
    x, y = X.reshape(n, LANES), Y.reshape(n, LANES)
    for lane in range(LANES):
        want = fast_iteration_numpy(prog, w_prog, x[:, lane].copy())
        np.testing.assert_allclose(y[:, lane], want, rtol=2e-6, atol=1e-6)
    ps, qs = prog.edges[0::2] // LANES, prog.edges[1::2] // LANES
    trace = h0[: k * LANES].reshape(k, LANES) + y[ps] * x[qs]
    np.testing.assert_allclose(H[: k * LANES].reshape(k, LANES), trace, rtol=1e-5, atol=1e-6)


def test_fast_program_of_chosen_rows_keeps_their_edges_only():
    rng = np.random.default_rng(3)
    post, pre, _ = _random_network(rng, 50, 200)
    rows = np.zeros(50, dtype=bool)
    rows[::3] = True
    prog = prepare_fast(50, post, pre, rows)
    assert prog.meta[3] == rows.sum()
    assert np.all(rows[post[prog.edge_order]])
    assert prog.meta[1] == rows[post].sum()
    kept = np.lexsort((pre[prog.edge_order], post[prog.edge_order]))
    assert np.array_equal(kept, np.arange(kept.size))  # sorted by (post, pre)


def test_fast_plastic_episodes_agree_with_the_reference():
    """The published plastic CartPole episodes (80 networks x 6 points x 20 seeds):
    measured 99.92% identical rewards; every point mean within 1.3%."""
    total = same = 0
    for r in load_golden("cartpole_plastic"):
        net = grow_network(Genome.from_dict(r["genome"]), 4, 2)
        pts = r["points"]
        points = Points([p["eta"] for p in pts], [p["decay"] for p in pts], 0)
        ev = evaluate(net, Episodes("cartpole", seeds=pts[0]["seeds"]), points, "fast")
        for i, p in enumerate(pts):
            want = np.array(p["rewards"])
            total += want.size
            same += int((ev.rewards[i] == want).sum())
            assert ev.rewards[i].mean() == pytest.approx(want.mean(), rel=0.02)
    assert total == 80 * 6 * 20
    assert same / total >= 0.995


def test_fast_frozen_episodes_agree_with_the_reference():
    """Measured: 99.99% of the 400 x 20 published frozen CartPole episodes (one episode
    differs)."""
    total = same = 0
    for r in load_golden("cartpole_networks"):
        if not r.get("pool_rewards"):
            continue
        net = Network.from_record(r, 4, 2)
        assert fast_form(net) == "fast"
        ev = evaluate(net, Episodes("cartpole", seeds=r["pool_eval_seeds"]), Points.one(), "fast")
        total += len(r["pool_rewards"])
        same += int((ev.rewards[0] == np.array(r["pool_rewards"])).sum())
    assert total == 400 * 20
    assert same / total >= 0.999


def test_fast_backend_is_the_exact_one_where_the_reference_sums_sequentially():
    """Every published Acrobot network has N >= 256 and E < 16 N (the reference's
    sequential sum): there the fast backend runs the exact kernels, so every statistic of
    every episode, frozen, plastic and OFF->ON, |dw| sums included, has the exact bits."""
    records = load_golden("acrobot_networks")
    nets = [Network.from_record(r, 6, 3) for r in records]
    assert all(fast_form(net) == "lanes" for net in nets)
    points = Points([0.0, -0.01, 0.05, 0.05], [0.0, 0.01, 0.0, 0.01], [0, 0, 0, 1])
    episodes = Episodes("acrobot", seeds=tuple(range(42, 58)), variant="link2_mass_2x")
    switched = 0
    for net in nets[::25]:
        exact = evaluate(net, episodes, points)
        fast = evaluate(net, episodes, points, "fast")
        for field in ("rewards", "lengths", "phase1_rewards", "dw1_sum", "dw2_sum"):
            want, got = getattr(exact, field), getattr(fast, field)
            assert np.array_equal(want, got, equal_nan=True), field
        assert (fast.dw1_sum[1:3] > 0).all() and (fast.dw1_sum[3] == 0).all()
        switched += int((fast.dw2_sum[3] > 0).sum())  # OFF->ON episodes past the switch
    assert switched > 0


def _reaches_not_all(net):
    return not rows_reaching(net.n_neurons, net.post, net.pre, net.outputs).all()


def test_fast_rewards_only_runs_the_same_episodes():
    """weight_changes=False drops the neurons that reach no output: in the fast form too
    every reward and length keeps its bits."""
    net = next(
        net
        for net in (Network.from_record(r, 4, 2) for r in load_golden("cartpole_networks"))
        if net.n_neurons == 100 and _reaches_not_all(net)
    )
    assert fast_form(net) == "fast"
    episodes = Episodes("cartpole", seeds=tuple(range(42, 50)))
    points = Points.grid([0.0, -0.01, 0.05], [0.0, 0.01])
    full = evaluate(net, episodes, points, "fast")
    lean = evaluate(net, episodes, points, "fast", weight_changes=False)
    assert np.array_equal(full.rewards, lean.rewards)
    assert np.array_equal(full.lengths, lean.lengths)
    assert np.isnan(lean.dw1_sum).all() and np.isfinite(full.dw1_sum).all()


def test_fast_backend_refuses_general_rules_and_is_validated():
    r = load_golden("cartpole_networks")[0]
    net = Network.from_record(r, 4, 2)
    with pytest.raises(ValueError, match="'fast' backend runs the 5-argument rules"):
        evaluate(net, Episodes("cartpole", seeds=(42,), rule="abcd"), Points.one(0.01), "fast")
    with pytest.raises(ValueError, match="unknown backend 'fastest'"):
        FitnessTask("cartpole", backend="fastest")


def test_a_fast_sweep_or_campaign_run_is_another_one_than_the_exact():
    """The backend is part of a sweep's identity (its manifest settings; absent for the
    exact one, so existing sweeps keep their fingerprints) and of a campaign run's key."""
    from morphoplast.runs.campaign import campaign_specs
    from morphoplast.runs.cli import compose
    from morphoplast.runs.sweep import sweep_spec

    exact = sweep_spec(compose("sweep", ["study=primary"]))
    fast = sweep_spec(compose("sweep", ["study=primary", "backend=fast"]))
    assert "backend" not in exact.settings() and fast.settings()["backend"] == "fast"
    with pytest.raises(ValueError, match="unknown backend 'fastest'"):
        sweep_spec(compose("sweep", ["study=primary", "backend=fastest"]))
    small = ["campaign=demo", "conditions=[A]", "seeds=[1]"]
    (a,) = campaign_specs(compose("campaign", small))
    (b,) = campaign_specs(compose("campaign", [*small, "backend=fast"]))
    assert b.key == f"{a.key}/fast" and "backend" not in a.params()
    assert b.params()["backend"] == "fast" and b.task.backend == "fast"
    assert fast.settings()["fast_revision"] == b.params()["fast_revision"] == FAST_REVISION
    assert "fast_revision" not in a.params()


def test_a_fast_dataset_or_checkpoint_of_another_revision_is_refused(tmp_path, monkeypatch):
    """The fast backend's results change with its revision: a fast sweep's directory or a
    fast campaign run's checkpoint written under another one is refused, not extended."""
    from morphoplast.evaluation import evaluator
    from morphoplast.evo.algorithm import load_checkpoint, save_checkpoint
    from morphoplast.runs.campaign import campaign_specs
    from morphoplast.runs.cli import compose
    from morphoplast.runs.parts import PartWriter
    from morphoplast.runs.sweep import sweep_schema, sweep_spec

    spec = sweep_spec(compose("sweep", ["study=primary", "backend=fast"]))
    (run,) = campaign_specs(compose("campaign", ["campaign=demo", "conditions=[A]",
                                                 "seeds=[1]", "backend=fast"]))  # fmt: skip
    schema = sweep_schema(spec.param_names)
    PartWriter(tmp_path / "sweep", schema, spec.settings()).open()
    checkpoint = tmp_path / "checkpoint.json"
    save_checkpoint(checkpoint, run.seed, run.ga, 0, [], [], {}, run.params())
    monkeypatch.setattr(evaluator, "FAST_REVISION", FAST_REVISION + 1)
    with pytest.raises(ValueError, match="different dataset"):
        PartWriter(tmp_path / "sweep", schema, spec.settings()).open()
    with pytest.raises(ValueError, match="belongs to another run.*fast_revision"):
        load_checkpoint(checkpoint, run.seed, run.ga, run.params())
