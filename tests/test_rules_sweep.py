"""A sweep over an abcd grid: one Parquet column per parameter, the per-parameter
analysis (oracle, regret, split-half CV, harm, effect sizes, sign tests)."""

import json

import numpy as np
import pandas as pd
import pytest
from mlflow.tracking import MlflowClient
from morphoplast.runs.cli import main
from morphoplast.runs.parts import read_manifest


@pytest.fixture(scope="module")
def pool_dir(tmp_path_factory):
    out = tmp_path_factory.mktemp("pool") / "cartpole"
    assert main(["pool", "n_seeds=60", "chunk=30", "executor=serial", f"out={out}"]) == 0
    return out


def test_abcd_sweep_through_the_rule_analysis(pool_dir, tmp_path):
    out, analysis = tmp_path / "sweep", tmp_path / "analysis"
    args = ["sweep", "study=abcd_static", "executor=serial", "chunk=2",
            "filter.per_stratum=2", "grid.eta=[-0.02,0.0,0.02]", "grid.decay=[0.01]",
            "grid.params.A=[1.0,0.5]", "grid.params.B=[-0.05,0.0,0.05]", "grid.params.C=[0.0]",
            "seeds=[42,43,44,45]", f"pool={pool_dir}", f"out={out}",
            f"analysis_out={analysis}", f"tracking_uri=sqlite:///{tmp_path / 'm.db'}"]  # fmt: skip
    assert main(args) == 0
    rows = pd.read_parquet(out)
    for col in ("A", "B", "C", "D"):
        assert rows[col].dtype == np.float64
    assert len(rows) == rows.network_id.nunique() * 3 * 2 * 3
    assert read_manifest(out)["settings"]["params"]["B"] == [-0.05, 0.0, 0.05]
    # A=1, B=C=D=0 at eta 0.02: bit-identical to the published rule's sweep row
    pub = tmp_path / "pub"
    pub_args = ["sweep", "study=primary", "executor=serial", "chunk=2", "filter.per_stratum=2",
                "grid.eta=[0.02]", "grid.decay=[0.01]", "seeds=[42,43,44,45]",
                f"pool={pool_dir}", f"out={pub}", "analyze=false"]  # fmt: skip
    assert main(pub_args) == 0
    published = pd.read_parquet(pub).set_index("network_id")
    same = rows[(rows.eta == 0.02) & (rows.A == 1.0) & (rows.B == 0.0)].set_index("network_id")
    for nid, row in same.iterrows():
        assert list(row.rewards) == list(published.loc[nid].rewards)
        assert list(row.mean_abs_dw) == list(published.loc[nid].mean_abs_dw)
    summary = pd.read_csv(analysis / "rule_summary.csv").iloc[0]
    gains = rows.assign(
        gain=[
            np.mean(a) - np.mean(b)
            for a, b in zip(rows.rewards, rows.baseline_rewards, strict=True)
        ]
    )
    assert summary.oracle_gain == pytest.approx(gains.groupby("network_id").gain.max().mean())
    assert summary.regret >= 0 and 0 <= summary.harm <= 1
    effects = pd.read_csv(analysis / "rule_effects.csv")
    assert set(effects.parameter) == {"eta", "decay", "A", "B", "C", "D"}
    ref = effects[(effects.parameter == "A") & (effects.value == 1.0)].iloc[0]
    assert ref.reference == 1.0 and ref.d_z == 0.0
    signs = pd.read_csv(analysis / "rule_signs.csv")
    assert set(signs.parameter) == {"eta", "B"}
    assert (analysis / "rule_report.md").exists()
    json.dumps(read_manifest(out))  # the manifest stays JSON

    # `morphoplast analyze` on the same sweep: the same tables, and MLflow metrics
    again, uri = tmp_path / "again", f"sqlite:///{tmp_path / 'a.db'}"
    assert main(["analyze", f"sweep={out}", f"out={again}", f"tracking_uri={uri}"]) == 0
    for name in ("summary", "effects", "signs"):
        got = pd.read_csv(again / f"rule_{name}.csv")
        pd.testing.assert_frame_equal(got, pd.read_csv(analysis / f"rule_{name}.csv"))
    assert "Rule sweep: abcd" in (again / "report.md").read_text()
    client = MlflowClient(tracking_uri=uri)
    (run,) = client.search_runs(
        [e.experiment_id for e in client.search_experiments()], "tags.analysis = 'true'"
    )
    metrics = run.data.metrics
    assert metrics[f"rule.{out.name}.oracle_gain"] == pytest.approx(summary.oracle_gain)
    assert f"rule.{out.name}.sign_test_p.B" in metrics


def test_a_parameter_the_rule_does_not_have_stops_the_sweep(pool_dir, tmp_path):
    args = ["sweep", "study=abcd_static", "executor=serial", f"pool={pool_dir}",
            f"out={tmp_path / 's'}", "+grid.params.tau=[2.0]"]  # fmt: skip
    assert main(args) == 2
    assert not (tmp_path / "s").exists()
