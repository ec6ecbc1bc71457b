"""Pools and sweeps: the published pool regenerated, the random-RNN control, a small sweep
end to end, kill-and-resume, bad configs, and the golden non-stationary rows via a sweep."""

import json
import signal
import subprocess
import sys
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from golden import load_golden
from morphoplast.development import random_genome
from morphoplast.runs.cli import main
from scipy.sparse import csr_matrix
from scipy.sparse.csgraph import connected_components

START = 3_000_000


def cli(*args):
    return subprocess.run(
        [sys.executable, "-m", "morphoplast.runs.cli", *args], capture_output=True, text=True
    )


@pytest.fixture(scope="module")
def pool_dir(tmp_path_factory):
    out = tmp_path_factory.mktemp("pool") / "cartpole"
    assert main(["pool", "n_seeds=200", "chunk=50", "executor=serial", f"out={out}"]) == 0
    return out


def test_pool_regenerates_the_published_genomes(pool_dir):
    pool = pd.read_parquet(pool_dir)
    assert (pool.seed == START + pool.network_id).all()
    for row in pool.itertuples():
        assert json.loads(row.genome) == random_genome(row.seed).to_dict()
        assert row.n_neurons >= 6 and row.n_edges >= 5
        assert list(row.baseline_seeds) == list(range(row.seed, row.seed + 20))
    golden = [r for r in load_golden("cartpole_networks") if r["network_id"] < 200]
    assert golden, "the golden pool has networks among the first 200 seeds"
    by_id = pool.set_index("network_id")
    for r in golden:
        row = by_id.loc[r["network_id"]]
        assert json.loads(row.genome) == r["genome"]
        assert row.n_edges == r["n_edges"] and row.n_neurons == r["n_neurons"]
        assert list(row.baseline_rewards) == r["pool_rewards"]
        assert row.stratum == r["stratum"]


def test_pool_minimum_size_follows_the_task(pool_dir, tmp_path):
    """The published pools keep >= 6 neurons; another task's pool keeps the networks it can
    evaluate (LunarLander: 8 inputs + 4 outputs), unless min_neurons is given."""
    from morphoplast.development import grow_network
    from morphoplast.runs.parts import read_manifest

    assert read_manifest(pool_dir)["settings"]["min_neurons"] == 6
    out = tmp_path / "lunar"
    args = ["pool", "task=lunarlander", "n_seeds=40", "episodes=1", "executor=serial"]
    assert main([*args, f"out={out}"]) == 0
    assert read_manifest(out)["settings"]["min_neurons"] == 12
    kept = pd.read_parquet(out)
    nets = [grow_network(random_genome(s, 10, 10), 8, 4) for s in range(40)]
    valid = [s for s, n in enumerate(nets) if n.n_neurons >= 12 and n.n_edges >= 5]
    assert sorted(kept.seed) == valid
    assert any(6 <= n.n_neurons < 12 and n.n_edges >= 5 for n in nets)
    assert main([*args, "min_neurons=6", f"out={tmp_path / 'lunar6'}"]) == 0
    assert len(pd.read_parquet(tmp_path / "lunar6")) > len(kept)


def test_pool_strata_follow_the_baseline(pool_dir):
    pool = pd.read_parquet(pool_dir)
    bounds = [
        (-np.inf, 200, "weak"),
        (200, 350, "low_mid"),
        (350, 450, "high_mid"),
        (450, 475, "near_perfect"),
        (475, np.inf, "perfect"),
    ]
    for row in pool.itertuples():
        (name,) = [s for lo, hi, s in bounds if lo <= row.baseline_mean < hi]
        assert row.stratum == name
        assert row.baseline_mean == pytest.approx(np.mean(row.baseline_rewards))


def test_rerunning_a_pool_keeps_it(pool_dir):
    before = pd.read_parquet(pool_dir)
    assert main(["pool", "n_seeds=200", "chunk=50", "executor=serial", f"out={pool_dir}"]) == 0
    pd.testing.assert_frame_equal(pd.read_parquet(pool_dir), before)
    result = cli("pool", "n_seeds=300", "chunk=50", "executor=serial", f"out={pool_dir}")
    assert result.returncode == 2 and "different dataset" in result.stderr


def _control_pool(source, out):
    return main(
        ["pool", "control.enabled=true", f"control.source_pool={source}", "executor=serial",
         f"out={out}"]
    )  # fmt: skip


def test_random_rnn_control_pool(pool_dir, tmp_path):
    out = tmp_path / "control"
    assert _control_pool(pool_dir, out) == 0
    control = pd.read_parquet(out)
    pool = pd.read_parquet(pool_dir).set_index("network_id")
    competent = pool[pool.stratum != "weak"]
    assert len(control) == 5 * len(competent)
    assert set(control.source) == {"random"}
    for row in control.itertuples():
        src = pool.loc[row.source_network]
        edges = np.array(json.loads(row.edges))
        assert row.n_neurons == src.n_neurons and len(edges) == src.n_edges
        pre, post = edges[:, 0].astype(int) - 1, edges[:, 1].astype(int) - 1
        assert (pre != post).all()  # no self-loops
        assert len(set(zip(pre, post, strict=True))) == len(edges)  # without replacement
        assert ((edges[:, 2] >= 0.01) & (edges[:, 2] <= 1.0)).all()
        graph = csr_matrix((np.ones(len(pre)), (pre, post)), shape=(row.n_neurons,) * 2)
        assert connected_components(graph, directed=True, connection="weak")[0] == 1
        assert list(row.baseline_seeds) == list(src.baseline_seeds)
    again = tmp_path / "again"
    assert _control_pool(pool_dir, again) == 0
    pd.testing.assert_frame_equal(pd.read_parquet(again), control)  # seeded


SMALL_SWEEP = [
    "study=primary",
    "executor=serial",
    "chunk=1",
    "filter.per_stratum=2",
    "grid.eta=[-0.02,0.0,0.02]",
    "grid.decay=[0.0,0.01]",
    "seeds=[42,43,44,45]",
]


def sweep_args(pool: Path, tmp: Path, *extra: str) -> list[str]:
    return [
        "sweep",
        *SMALL_SWEEP,
        f"pool={pool}",
        f"out={tmp / 'sweep'}",
        f"tracking_uri=sqlite:///{tmp / 'mlflow.db'}",
        *extra,
    ]


def test_small_sweep_rows(pool_dir, tmp_path):
    assert main(sweep_args(pool_dir, tmp_path, "analyze=false")) == 0
    rows = pd.read_parquet(tmp_path / "sweep")
    pool = pd.read_parquet(pool_dir)
    per_stratum = pool.groupby("stratum").size().clip(upper=2)
    assert rows.network_id.nunique() == per_stratum.sum()
    assert len(rows) == per_stratum.sum() * 6
    assert sorted(set(zip(rows.eta, rows.decay, strict=True))) == [
        (e, d) for e in (-0.02, 0.0, 0.02) for d in (0.0, 0.01)
    ]
    for row in rows.itertuples():
        assert len(row.rewards) == 4 and len(row.baseline_rewards) == 4
        if row.eta == 0.0:  # a frozen grid point is the baseline, episode by episode
            assert list(row.rewards) == list(row.baseline_rewards)
            assert max(row.mean_abs_dw) == 0.0
        assert pd.isna(row.variant) and row.protocol == "always"


def test_small_sweep_end_to_end_with_analysis_and_mlflow(pool_dir, tmp_path):
    from mlflow.tracking import MlflowClient

    analysis = tmp_path / "analysis"
    assert main(sweep_args(pool_dir, tmp_path, f"analysis_out={analysis}")) == 0
    strata = pd.read_csv(analysis / "tables" / "strata.csv")
    rows = pd.read_parquet(tmp_path / "sweep")
    assert set(strata.stratum) == set(rows.stratum)
    for row in strata.itertuples():  # the oracle gain is the best point's mean gain
        sub = rows[rows.stratum == row.stratum]
        gains = sub.assign(
            gain=[
                np.mean(a) - np.mean(b)
                for a, b in zip(sub.rewards, sub.baseline_rewards, strict=True)
            ]
        )
        oracle = gains.groupby("network_id").gain.max().mean()
        assert row.oracle_gain == pytest.approx(oracle)
    assert "Oracle" in (analysis / "report.md").read_text()
    figures = list((analysis / "figures").glob("*.png"))
    assert any(f.name.startswith("heatmap") for f in figures)
    assert all(f.stat().st_size > 5_000 for f in figures)
    client = MlflowClient(f"sqlite:///{tmp_path / 'mlflow.db'}")
    exp = client.get_experiment_by_name("sweeps")
    (run,) = client.search_runs([exp.experiment_id], "tags.analysis = 'true'")
    assert run.info.status == "FINISHED" and len(run.data.metrics) > 10
    assert {a.path for a in client.list_artifacts(run.info.run_id)} >= {
        "report.md",
        "tables",
        "figures",
    }


def _sweep_rows(directory: Path) -> pd.DataFrame:
    rows = pd.read_parquet(directory)
    for col in rows.columns:
        if rows[col].dtype == object and isinstance(rows[col].iloc[0], np.ndarray):
            rows[col] = rows[col].map(tuple)
    return rows.sort_values(["network_id", "eta", "decay"]).reset_index(drop=True)


# The sweep process kills itself with SIGKILL at a fixed moment (a poll of the parts from
# outside raced the sweep): right after its second part, or with its third one written to
# the temporary file and not yet renamed into place.
KILLED_AT = """
import os, signal, sys
from morphoplast.runs import parts
from morphoplast.runs.cli import main

moment, args = sys.argv[1], sys.argv[2:]
write, written = parts.PartWriter.write, []

def die(*_):
    os.kill(os.getpid(), signal.SIGKILL)

def write_then_maybe_die(self, index, rows):
    if moment == "writing" and len(written) == 2:
        parts.os.replace = die
    write(self, index, rows)
    written.append(index)
    if moment == "written" and len(written) == 2:
        die()

parts.PartWriter.write = write_then_maybe_die
sys.exit(main(args))
"""


@pytest.mark.parametrize("moment", ["written", "writing"])
def test_sweep_kill_and_resume_gives_the_same_rows(pool_dir, tmp_path, moment):
    ref = tmp_path / "ref"
    assert main(sweep_args(pool_dir, ref, "analyze=false")) == 0
    total = len(list((ref / "sweep").glob("part-*.parquet")))
    assert total > 3
    victim = tmp_path / "victim"
    args = sweep_args(pool_dir, victim, "analyze=false")
    killed = subprocess.run(
        [sys.executable, "-c", KILLED_AT, moment, *args],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
        text=True,
        timeout=300,
    )
    assert killed.returncode == -signal.SIGKILL, killed.stderr
    assert len(list((victim / "sweep").glob("part-*.parquet"))) == 2
    assert len(list((victim / "sweep").glob(".part-*.tmp"))) == (moment == "writing")
    assert main(args) == 0
    pd.testing.assert_frame_equal(_sweep_rows(victim / "sweep"), _sweep_rows(ref / "sweep"))
    assert not list((victim / "sweep").glob(".part-*.tmp")), "the unfinished part is tidied"


def test_rewards_only_sweep_has_the_same_episodes_and_no_weight_changes(pool_dir, tmp_path):
    """weight_changes=false (the Acrobot studies): every reward, length and baseline as with
    the |dw| sums, those NaN; the analysis still runs, and the sweep is another sweep."""
    full, fast = tmp_path / "full", tmp_path / "fast"
    extra = ("variant=gravity_2x", "switch_steps=[100]")
    assert main(sweep_args(pool_dir, full, *extra, "analyze=false")) == 0
    assert main(sweep_args(pool_dir, fast, *extra, "weight_changes=false",
                           f"analysis_out={fast / 'analysis'}")) == 0  # fmt: skip
    dw = ["mean_abs_dw", "phase1_mean_abs_dw", "phase2_mean_abs_dw"]
    a, b = _sweep_rows(full / "sweep"), _sweep_rows(fast / "sweep")
    pd.testing.assert_frame_equal(a.drop(columns=dw), b.drop(columns=dw))
    assert any(max(v) > 0 for v in a.mean_abs_dw)
    assert all(np.isnan(v).all() for col in dw for v in b[col])
    assert "Oracle" in (fast / "analysis" / "report.md").read_text()
    manifests = [json.loads((d / "sweep" / "_manifest.json").read_text()) for d in (full, fast)]
    assert manifests[0]["fingerprint"] != manifests[1]["fingerprint"]


@pytest.mark.parametrize(
    ("override", "message"),
    [
        ("weight_changes=maybe", "weight_changes must be true or false, got 'maybe'"),
        ("grid.eta=[]", "grid.eta must list at least one value"),
        ("grid.decay=[0.1,0.1]", "grid.decay repeats a value"),
        ("grid.decay=[2.0]", "grid.decay values must lie in [0, 1]"),
        ("variant=moon_gravity", "unknown variant 'moon_gravity'"),
        ("protocol=sometimes", "unknown protocol"),
        ("filter.strata=[excellent]", "unknown strata"),
        ("task=acrobot", "is a cartpole pool"),
    ],
)
def test_bad_sweeps_fail_before_any_work(pool_dir, tmp_path, override, message):
    result = cli(*sweep_args(pool_dir, tmp_path, override))
    assert result.returncode == 2, result.stderr
    assert message in result.stderr
    assert not (tmp_path / "sweep").exists()


@pytest.fixture(scope="module")
def golden_pool(tmp_path_factory):
    """The golden non-stationary networks pooled with their published genomes (1 in 5)."""
    ids = sorted({r["network_id"] for r in load_golden("cartpole_nonstationary")})[::5]
    records = [r for r in load_golden("cartpole_networks") if r["network_id"] in set(ids)]
    tmp = tmp_path_factory.mktemp("golden_pool")
    (tmp / "genomes.jsonl").write_text("".join(json.dumps(r) + "\n" for r in records))
    assert (
        main(["pool", f"input={tmp / 'genomes.jsonl'}", "executor=serial", f"out={tmp / 'pool'}"])
        == 0
    )
    return tmp / "pool", set(ids)


@pytest.mark.parametrize("variant", ["heavy_pole", "gravity_2x"])
@pytest.mark.parametrize("protocol", ["always", "off_on"])
def test_sweep_reproduces_the_golden_nonstationary_rows(golden_pool, tmp_path, variant, protocol):
    pool, ids = golden_pool
    name = f"{'nonstationary' if protocol == 'always' else 'off_on'}_{variant}"
    assert (
        main(
            [
                "sweep",
                f"study={name}",
                "filter.strata=null",
                f"pool={pool}",
                f"out={tmp_path / 'sweep'}",
                "executor=serial",
                "analyze=false",
            ]
        )
        == 0
    )
    rows = pd.read_parquet(tmp_path / "sweep").set_index(["network_id", "eta", "decay"])
    golden = [
        r
        for r in load_golden("cartpole_nonstationary")
        if r["network_id"] in ids and r["variant"] == variant and r["protocol"] == protocol
    ]
    same = 0
    for g in golden:
        row = rows.loc[(g["network_id"], g["eta"], g["decay"])]
        got = (
            np.mean(row.baseline_rewards),
            np.mean(row.rewards),
            np.mean(row.phase1_rewards),
            np.mean(row.phase2_rewards),
        )
        want = (
            g["baseline_total_reward"],
            g["plastic_total_reward"],
            g["plastic_phase1_reward"],
            g["plastic_phase2_reward"],
        )
        same += all(abs(a - b) <= 1e-9 for a, b in zip(got, want, strict=True))
    assert len(golden) == len(ids) * 22
    assert same / len(golden) >= 0.99
