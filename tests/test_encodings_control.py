"""The matched random-RNN control (EXTENSIONS.md E4) from a pool, and its analysis."""

import json

import numpy as np
import pandas as pd
import pytest
from morphoplast.evo.encodings.matched_control import (
    LengthDistribution,
    edge_lengths_sq,
    length_distribution,
    matched_connections,
)
from morphoplast.runs.analysis.controls import (
    competence_rates,
    controls_markdown,
    newcombe,
    plasticity_benefit,
    wilson,
)
from morphoplast.runs.cli import main
from morphoplast.runs.pool import network_of


@pytest.fixture(scope="module")
def pools(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("matched")
    pool = tmp / "pool"
    assert main(["pool", "n_seeds=150", "chunk=50", "episodes=5", "executor=serial",
                 f"out={pool}"]) == 0  # fmt: skip
    out = {"morphonas": pool}
    for kind in ("uniform", "matched"):
        out[kind] = tmp / kind
        assert main(["pool", "control.enabled=true", f"control.kind={kind}",
                     f"control.source_pool={pool}", "control.per_network=3",
                     "executor=serial", f"out={out[kind]}"]) == 0  # fmt: skip
    return out


def test_matched_control_matches_sizes_grid_and_length_support(pools):
    pool = pd.read_parquet(pools["morphonas"])
    matched = pd.read_parquet(pools["matched"])
    competent = pool[pool.stratum != "weak"].set_index("network_id")
    assert len(matched) == 3 * len(competent) > 0
    assert set(matched.source) == {"matched"}
    nets = [network_of(r, "cartpole") for r in competent.reset_index().to_dict("records")]
    dist = length_distribution(nets)
    for row in matched.itertuples():
        src = competent.loc[row.source_network]
        assert (row.n_neurons, row.n_edges) == (src.n_neurons, src.n_edges)
        edges = json.loads(row.edges)
        assert len({(s, t) for s, t, _ in edges}) == len(edges)  # without replacement
    # every control weight is one of the pool's weights (of that length)
    pool_weights = {w for ws in dist.weights for w in ws}
    assert all(w in pool_weights for e in matched.edges for _, _, w in json.loads(e))
    # seeded: the same pool again
    again = pools["matched"].parent / "again"
    assert main(["pool", "control.enabled=true", "control.kind=matched",
                 f"control.source_pool={pools['morphonas']}", "control.per_network=3",
                 "executor=serial", f"out={again}"]) == 0  # fmt: skip
    pd.testing.assert_frame_equal(pd.read_parquet(again), matched)


def test_matched_connections_follow_the_length_distribution():
    # the pool: lengths^2 1 (weights 0.1, 0.2) and 4 (weight 0.9) only
    dist = LengthDistribution((1, 4), (2, 1), ((0.1, 0.2), (0.9,)))
    rng = np.random.default_rng(0)
    lengths, weights = [], []
    for _ in range(200):
        conn = matched_connections(6, 5, 10, 10, dist, rng)
        pos = conn.positions
        d = pos[conn.source - 1] - pos[conn.target - 1]
        lsq = (d**2).sum(axis=1)
        assert set(lsq.tolist()) <= {1, 4}
        assert len(set(pos[:, 0] * 10 + pos[:, 1])) == 6  # distinct cells
        lengths += lsq.tolist()
        weights += [(int(lq), w) for lq, w in zip(lsq, conn.weight, strict=True)]
    assert all((lq == 1 and w in (0.1, 0.2)) or (lq == 4 and w == 0.9) for lq, w in weights)
    assert lengths.count(1) > lengths.count(4)  # length 1 twice as likely per pair
    from morphoplast.development.network import controller_network

    net = controller_network(conn, 4, 2)
    assert (edge_lengths_sq(net) > 0).all()


def test_intervals():
    lo, hi = wilson(5, 10)
    assert lo < 0.5 < hi and lo == pytest.approx(0.2366, abs=1e-4)
    lo, hi = newcombe(30, 100, 10, 100)
    assert lo < 0.2 < hi and lo > 0


def test_analysis_of_controls(pools, tmp_path):
    named = {k: pd.read_parquet(v) for k, v in pools.items()}
    rates = competence_rates(named)
    assert list(rates.pool) == ["morphonas", "uniform", "matched"]
    assert (rates.ci_low <= rates.rate).all() and (rates.rate <= rates.ci_high).all()
    sweeps = {}
    for kind in ("morphonas", "uniform", "matched"):
        pool = pools[kind]
        out = tmp_path / f"sweep_{kind}"
        assert main(["sweep", "study=control", f"pool={pool}", "grid.eta=[0.0,-0.02]",
                     "grid.decay=[0.01]", "seeds=[42,43]", "filter.limit=6", "analyze=false",
                     "executor=serial", f"out={out}", f"tracking_uri=sqlite:///{tmp_path}/m.db"]
                    ) == 0  # fmt: skip
        sweeps[kind] = pd.read_parquet(out)
    benefit = plasticity_benefit(sweeps, n_boot=500)
    assert set(benefit.sweep) == {"morphonas", "uniform", "matched"}
    full = benefit[benefit.subset == "all"]
    assert (full.mean_gain >= 0).all() and (full.networks == 6).all()
    assert (full.ci_low <= full.mean_gain + 1e-12).all()
    text = controls_markdown(rates, benefit)
    assert "Wilson" in text and "matched" in text
    # the same through `morphoplast analyze`: pools in order, roles.controls the sweeps
    sweep_dirs = [tmp_path / f"sweep_{k}" for k in ("morphonas", "uniform", "matched")]
    names = ",".join(d.name for d in sweep_dirs)
    pools_arg = ",".join(f"{k}:{pools[k]}" for k in ("morphonas", "uniform", "matched"))
    pools_arg = pools_arg.replace("morphonas:", "developmental:").replace("uniform:", "random:")
    out = tmp_path / "analysis"
    assert main(["analyze", f"sweep=[{','.join(map(str, sweep_dirs))}]",
                 f"pools={{{pools_arg}}}", f"roles={{controls:[{names}]}}", f"out={out}",
                 "n_boot=200", f"tracking_uri=sqlite:///{tmp_path}/m.db"]) == 0  # fmt: skip
    report = (out / "report.md").read_text()
    assert "MorphoNAS vs random-RNN controls" in report
    competence = pd.read_csv(out / "tables" / "control_competence.csv")
    assert list(competence.pool) == ["developmental", "random", "matched"]
    assert list(competence.rate) == pytest.approx(list(rates.rate))
    gains = pd.read_csv(out / "tables" / "control_benefit.csv")
    assert list(gains[gains.subset == "all"].sweep) == names.split(",")
