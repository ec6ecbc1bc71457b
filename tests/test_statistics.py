"""The statistics as the published numbers were computed (/work/shared/spec/STATISTICS.md):
the golden heavy-pole sweep imported and analysed end to end (every value of the published
analysis JSON that the sweep determines), hand-made tables with known answers per
statistic, the published-file import, compare's campaign statistics, and small real
sweeps and campaigns whose reports carry the new tables."""

from __future__ import annotations

import gzip
import json
import math
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from golden import GOLDEN_DIR, load_golden
from morphoplast.runs import analysis as A
from morphoplast.runs import compare as C
from morphoplast.runs.analysis import nonstationary as NS
from morphoplast.runs.cli import main
from scipy import stats

GOLDEN_SWEEP = GOLDEN_DIR / "analysis" / "B0_6_heavy_pole.parquet"
GOLDEN_JSON = GOLDEN_DIR / "analysis" / "B0_6_heavy_pole_analysis.json"
STRATA4 = ("low_mid", "high_mid", "near_perfect", "perfect")
# the always-on oracle of OFF->ON retention (golden README; not in the JSON)
ALWAYS_ON = {"low_mid": 50.383, "high_mid": 77.792, "near_perfect": 32.742, "perfect": 8.202}


def golden_file(path: Path) -> Path:
    if not path.is_file():
        pytest.fail(
            f"golden data missing: {path} (the tests need ../shared/golden beside the repo)"
        )
    return path


# ----------------------------------------------------------------------------- golden


@pytest.fixture(scope="module")
def golden_run(tmp_path_factory):
    """``morphoplast sweep import=<golden parquet>``: the import and its analysis."""
    tmp = tmp_path_factory.mktemp("golden")
    args = [
        "sweep",
        f"import={golden_file(GOLDEN_SWEEP)}",
        f"out={tmp / 'sweep'}",
        f"analysis_out={tmp / 'analysis'}",
        f"tracking_uri=sqlite:///{tmp / 'mlflow.db'}",
    ]
    assert main(args) == 0
    return tmp


def _row(table: pd.DataFrame, stratum: str, **where) -> pd.Series:
    m = table["stratum"] == stratum
    for k, v in where.items():
        m &= np.isclose(table[k], v)
    assert m.sum() == 1, (stratum, where)
    return table[m].iloc[0]


def golden_checks(tables: dict[str, pd.DataFrame], published: dict) -> list[tuple]:
    """(name, published value, ours, rule) for every value of the published analysis JSON
    that the sweep parquet determines, plus the README's always-on oracle. Rules: an int
    ``d`` = rounded to d decimals as printed, "rel" = dw means to 1e-12 relative, "exact"."""
    J, T = published, tables
    out = []
    for s in STRATA4:
        d, r = J["disruption"][s], _row(T["disruption"], s)
        out += [
            (f"disruption.{s}.n_networks", d["n_networks"], r.n_networks, "exact"),
            (f"disruption.{s}.phase1_mean", d["phase1_mean"], r.phase1_mean, 2),
            (f"disruption.{s}.phase2_mean", d["phase2_mean"], r.phase2_mean, 2),
            (f"disruption.{s}.phase1_pct", d["phase1_pct"], 100 * r.phase1_share, 1),
            (f"disruption.{s}.phase2_pct", d["phase2_pct"], 100 * r.phase2_share, 1),
            (f"disruption.{s}.survival_rate", d["survival_rate"], 100 * r.survival_rate, 1),
            (f"disruption.{s}.phase2_std", d["phase2_std"], r.phase2_std, 2),
        ]
        for lam in (0.0, 0.01):
            b, r = J["best_eta"][s][f"d={lam}"], _row(T["best_eta"], s, decay=lam)
            name = f"best_eta.{s}.d={lam}"
            out += [
                (f"{name}.best_eta", b["best_eta"], r.best_eta, "exact"),
                (f"{name}.delta_phase2", b["delta_phase2"], r.gain_phase2, 2),
                (f"{name}.delta_total", b["delta_total"], r.gain_total, 2),
                (f"{name}.dw", b["dw"], r.dw_phase2, "rel"),
                (f"{name}.n_per_eta", b["n_per_eta"], r.n_per_eta, "exact"),
            ]
        a, r = J["plasticity_activity"][s], _row(T["plasticity_activity"], s)
        name = f"plasticity_activity.{s}"
        out += [
            (f"{name}.n", a["n"], r.n, "exact"),
            (f"{name}.phase1_dw_mean", a["phase1_dw_mean"], r.dw_phase1_mean, "rel"),
            (f"{name}.phase2_dw_mean", a["phase2_dw_mean"], r.dw_phase2_mean, "rel"),
            (f"{name}.phase1_pct_active", a["phase1_pct_active"], 100 * r.phase1_active, 1),
            (f"{name}.phase2_pct_active", a["phase2_pct_active"], 100 * r.phase2_active, 1),
        ]
        p, r = J["per_network"]["per_stratum"][s], _row(T["phase2_helped"], s)
        name = f"per_network.per_stratum.{s}"
        out += [
            (f"{name}.n", p["n"], r.n, "exact"),
            (f"{name}.helped", p["helped"], r.helped, "exact"),
            (f"{name}.pct_helped", p["pct_helped"], 100 * r.frac_helped, 1),
            (f"{name}.mean_delta", p["mean_delta"], r.mean_delta, 2),
            (f"{name}.median_delta", p["median_delta"], r.median_delta, 2),
        ]
        w, r = J["dw_vs_improvement"][s], _row(T["dw_vs_improvement"], s)
        out += [
            (f"dw_vs_improvement.{s}.n", w["n"], r.n, "exact"),
            (f"dw_vs_improvement.{s}.spearman_rho", w["spearman_rho"], r.spearman_rho, 3),
            (f"dw_vs_improvement.{s}.p_value", w["p_value"], r.p_value, 4),
        ]
        c, r = J["phase1_cost"][s], _row(T["phase1_cost"], s)
        out += [
            (f"phase1_cost.{s}.best_eta", c["best_eta"], r.best_eta, "exact"),
            (f"phase1_cost.{s}.phase1_cost", c["phase1_cost"], r.phase1_cost, 2),
            (f"phase1_cost.{s}.phase2_gain", c["phase2_gain"], r.phase2_gain, 2),
            (f"phase1_cost.{s}.net_total", c["net_total"], r.net_total, 2),
            (f"phase1_cost.{s}.n_per_eta", c["n_per_eta"], r.n_per_eta, "exact"),
        ]
        out.append(
            (
                f"adaptation_premium.{s}.nonstat_oracle_mean",
                J["adaptation_premium"][s]["nonstat_oracle_mean"],
                _row(T["strata"], s).oracle_gain,
                2,
            )
        )
        out.append(
            (
                f"README.always_on_oracle.{s}",
                ALWAYS_ON[s],
                _row(T["always_on_oracle"], s).always_oracle,
                3,
            )
        )
    helped, pn = T["phase2_helped"], J["per_network"]
    out += [
        ("per_network.overall_helped", pn["overall_helped"], helped.helped.sum(), "exact"),
        ("per_network.overall_total", pn["overall_total"], helped.n.sum(), "exact"),
        ("n_networks", J["n_networks"], T["strata"].n_networks.sum(), "exact"),
        ("switch_step", J["switch_step"], T["disruption"].switch_step.iloc[0], "exact"),
    ]
    return out


def _leaves(obj, prefix=""):
    """The numeric leaves of a JSON object as {dotted path: value}."""
    if isinstance(obj, dict):
        out = {}
        for k, v in obj.items():
            out |= _leaves(v, f"{prefix}{k}.")
        return out
    if isinstance(obj, int | float) and not isinstance(obj, bool):
        return {prefix[:-1]: obj}
    return {}


def _agrees(expected, got, rule) -> bool:
    if rule == "exact":
        return float(got) == float(expected)
    if rule == "rel":
        return abs(got - expected) <= 1e-12 * abs(expected)
    # printed to `rule` decimals: the published round() of ours gives the printed value,
    # and we are within half a unit of its last digit
    return round(float(got), rule) == expected and abs(got - expected) <= 0.5 * 10**-rule + 1e-9


def test_golden_sweep_reproduces_the_published_analysis(golden_run):
    published = json.loads(golden_file(GOLDEN_JSON).read_text())
    names = [
        "strata",
        "disruption",
        "best_eta",
        "plasticity_activity",
        "phase2_helped",
        "dw_vs_improvement",
        "phase1_cost",
        "always_on_oracle",
    ]
    tables = {n: pd.read_csv(golden_run / "analysis" / "tables" / f"{n}.csv") for n in names}
    checks = golden_checks(tables, published)
    bad = [(n, e, g) for n, e, g, rule in checks if not _agrees(e, g, rule)]
    assert not bad, bad
    # every numeric value of the JSON is checked except the adaptation premium's static
    # side, which needs the unpublished 248-point static sweep (golden README)
    leaves = _leaves(published)
    checked = {n for n, *_ in checks if not n.startswith("README.")}
    assert checked <= set(leaves)
    left = {n for n in set(leaves) - checked}
    assert all(n.startswith("adaptation_premium.") for n in left)
    assert not any(n.endswith(".nonstat_oracle_mean") for n in left)
    assert len(left) == 4 * 9 and len(checked) == 148  # + the README's 4 always-on means
    # the README's 88 (rounded and dw values; the counts come on top) are among them
    assert sum(rule != "exact" for *_, rule in checks) >= 88


def test_golden_import_dataset_report_and_metrics(golden_run):
    from mlflow.tracking import MlflowClient

    manifest = json.loads((golden_run / "sweep" / "_manifest.json").read_text())
    s = manifest["settings"]
    assert s["kind"] == "sweep" and s["per_episode"] is False and s["task"] == "cartpole"
    assert s["imported"]["format"] == "nonstationary_parquet"
    assert s["imported"]["sha256"].startswith("05300a95")
    assert manifest["rows"] == 51_964 and manifest["networks"] == 2_362
    p = A.load_sweep(golden_run / "sweep")
    assert len(p) == 51_964 and not p["per_episode"].any()
    assert set(p["condition"].astype(str)) == {"heavy_pole_s200"}
    report = (golden_run / "analysis" / "report.md").read_text()
    for title in (
        "Oracle gain, % improved, best fixed point and regret",
        "Harm (η ≠ 0 rows",
        "Ceiling-corrected capture",
        "Cohen's d over rows, Welch p",
        "Oracle η sign",
        "Stratum transitions",
        "Non-stationary: disruption",
        "Non-stationary: best η per λ",
        "Non-stationary: plasticity activity",
        "Non-stationary: phase-2 % helped",
        "Non-stationary: phase-1 cost",
        "Notes: how the published numbers were computed",
    ):
        assert title in report, title
    assert "Unavailable: the sweep has no per-episode rewards." in report
    assert "1,053/2,362 helped" in report and "+77.792" in report
    client = MlflowClient(f"sqlite:///{golden_run / 'mlflow.db'}")
    exp = client.get_experiment_by_name("sweeps")
    (run,) = client.search_runs([exp.experiment_id], "tags.analysis = 'true'")
    m = run.data.metrics
    assert m["B0_6_heavy_pole.high_mid.phase2_helped.helped"] == 225
    assert m["B0_6_heavy_pole.high_mid.always_on_oracle.always_oracle"] == pytest.approx(77.7916)
    assert m["B0_6_heavy_pole.high_mid.oracle_gain"] == pytest.approx(81.15, abs=0.005)
    assert "B0_6_heavy_pole.high_mid.cv_transfer" not in m  # unavailable, not 0
    figures = {f.name for f in (golden_run / "analysis" / "figures").glob("*.png")}
    assert {"phase2_B0_6_heavy_pole.png", "transitions_B0_6_heavy_pole.png"} <= figures
    # a rerun keeps the dataset; another file into the same directory is refused
    assert (
        main(["sweep", f"import={GOLDEN_SWEEP}", f"out={golden_run / 'sweep'}", "analyze=false"])
        == 0
    )
    other = golden_run / "other.jsonl"
    other.write_text(json.dumps(_rnn_record(1, 2, 0.0, 0.0, 300.0, 300.0)) + "\n")
    assert main(["sweep", f"import={other}", f"out={golden_run / 'sweep'}", "analyze=false"]) == 2


def test_golden_ties_follow_the_file_order(golden_run):
    """Sorting the rows before the arg-max moves the Low-mid rho from -0.051 to +0.491
    (golden README): the file order is the published tie rule."""
    p = A.load_sweep(golden_run / "sweep")
    rho = NS.dw_vs_improvement(p).set_index("stratum")["spearman_rho"]
    assert round(rho["low_mid"], 3) == -0.051
    s = p.sort_values(["network_id", "eta", "decay"], kind="stable").reset_index(drop=True)
    rho_sorted = NS.dw_vs_improvement(s).set_index("stratum")["spearman_rho"]
    assert round(rho_sorted["low_mid"], 3) == 0.491


# ----------------------------------------------------------------------------- hand-made


def means_frame(rows: list[dict], switch=None, variant=None) -> pd.DataFrame:
    """A prepared-compatible imported frame (per-row means) from dicts with network_id,
    stratum, eta, decay, gain, baseline and optionally the phase columns."""
    out = []
    for r in rows:
        out.append(
            {
                "network_id": r["network_id"],
                "source": "morphonas",
                "stratum": r["stratum"],
                "variant": variant,
                "switch_step": switch,
                "protocol": r.get("protocol", "always"),
                "eta": r["eta"],
                "decay": r["decay"],
                "n_episodes": 20,
                "reward": r["baseline"] + r["gain"],
                "baseline": r["baseline"],
                "gain": r["gain"],
                "baseline_phase1": r.get("baseline_phase1", np.nan),
                "baseline_phase2": r.get("baseline_phase2", np.nan),
                "gain_phase1": r.get("gain_phase1", np.nan),
                "gain_phase2": r.get("gain_phase2", np.nan),
                "dw_phase1": r.get("dw_phase1", np.nan),
                "dw_phase2": r.get("dw_phase2", np.nan),
            }
        )
    return pd.DataFrame(out)


def grid_rows(net, stratum, base, gains: dict, **extra):
    row = {"network_id": net, "stratum": stratum, "baseline": base, **extra}
    return [row | {"eta": e, "decay": d, "gain": g} for (e, d), g in gains.items()]


def test_oracle_ties_take_the_first_row_in_file_order():
    gains = {(-0.01, 0.0): 5.0, (0.0, 0.0): 0.0, (0.01, 0.0): 5.0}
    fwd = A.network_table(means_frame(grid_rows(1, "high_mid", 400.0, gains)))
    rev_rows = grid_rows(1, "high_mid", 400.0, gains)[::-1]
    rev = A.network_table(means_frame(rev_rows))
    assert fwd.oracle_eta.iloc[0] == -0.01 and rev.oracle_eta.iloc[0] == 0.01
    assert fwd.oracle_gain.iloc[0] == rev.oracle_gain.iloc[0] == 5.0
    # a per-stratum cell tie goes to the first in ascending (eta, lambda), whatever the rows
    b = A.best_fixed(means_frame(rev_rows)).iloc[0]
    assert (b.best_fixed_eta, b.best_fixed_decay, b.best_fixed_gain) == (-0.01, 0.0, 5.0)


def test_all_zero_networks_are_eta_zero_not_anti_hebbian():
    gains = {(-0.02, 0.0): 0.0, (-0.01, 0.0): 0.0, (0.0, 0.0): 0.0, (0.01, 0.0): -3.0}
    rows = grid_rows(1, "perfect", 500.0, gains) + grid_rows(2, "perfect", 500.0, gains)
    rows += grid_rows(3, "perfect", 480.0, {**gains, (0.01, 0.0): 4.0})
    f = means_frame(rows)
    s = A.oracle_summary(f).iloc[0]
    assert s.n_oracle_eta_zero == 2 and s.n_oracle_eta_neg == 0 and s.n_oracle_eta_pos == 1
    assert s.frac_oracle_eta_zero == pytest.approx(1 - s.frac_improved)
    assert s.n_oracle_eta_neg_file == 2  # file order: the first row (eta -0.02) wins
    assert s.n_oracle_eta_pos_improved == 1 and s.n_oracle_eta_neg_improved == 0
    dist = A.oracle_eta_distribution(f).set_index("eta")["n_networks"]
    assert dist.to_dict() == {0.0: 2, 0.01: 1}
    only_zero = means_frame(grid_rows(1, "perfect", 500.0, dict.fromkeys(gains, 0.0)))
    st = A.stratum_table(only_zero, n_boot=50).iloc[0]
    assert math.isnan(st.regret) and st.cohens_d == 0 and st.capture == 0
    assert st.harm_rate == 0 and st.normalised_harm == 0


def test_regret_and_best_fixed_cell():
    rows = grid_rows(1, "high_mid", 400.0, {(0.0, 0.0): 0.0, (-0.01, 0.0): 10.0, (0.01, 0.0): 30.0})
    rows += grid_rows(
        2, "high_mid", 400.0, {(0.0, 0.0): 0.0, (-0.01, 0.0): 20.0, (0.01, 0.0): -10.0}
    )
    b = A.best_fixed(means_frame(rows)).iloc[0]
    assert (b.best_fixed_eta, b.best_fixed_gain) == (-0.01, 15.0)
    assert b.regret == pytest.approx(1 - 15 / 25)


def test_oracle_ci_is_the_published_bootstrap():
    rows = []
    rng = np.random.default_rng(3)
    for net in range(7):
        rows += grid_rows(
            net, "low_mid", 250.0, {(0.0, 0.0): 0.0, (-0.01, 0.0): float(rng.integers(-9, 30))}
        )
    f = means_frame(rows)
    ci = A.oracle_ci(f, n_boot=500).iloc[0]
    n = A.network_table(f)
    cell = A.prepare(f).query("eta == -0.01")["gain"].to_numpy()
    o = n.sort_values("network_id")["oracle_gain"].to_numpy()
    g = np.random.default_rng(42)  # the published loop
    fixed = [g.choice(cell, size=len(cell), replace=True).mean() for _ in range(500)]
    orac = [g.choice(o, size=len(o), replace=True).mean() for _ in range(500)]
    assert (ci.fixed_ci_low, ci.fixed_ci_high) == tuple(np.percentile(fixed, [2.5, 97.5]))
    assert (ci.oracle_ci_low, ci.oracle_ci_high) == tuple(np.percentile(orac, [2.5, 97.5]))


def test_cohens_d_over_rows_welch_and_row_bootstrap():
    anti = np.array([4.0, 6.0, 9.0, 1.0, 5.0, 7.0])
    hebb = np.array([-2.0, 0.0, 3.0, -5.0, 1.0, -1.0])
    rows = []
    for net in range(3):  # two anti and two Hebbian rows per network, plus eta = 0 rows
        gains = {(-0.02, 0.0): anti[2 * net], (-0.01, 0.0): anti[2 * net + 1]}
        gains |= {(0.01, 0.0): hebb[2 * net], (0.02, 0.0): hebb[2 * net + 1], (0.0, 0.0): 0.0}
        rows += grid_rows(net, "low_mid", 250.0, gains)
    d = A.cohens_d(means_frame(rows), n_boot=2000, seed=7).iloc[0]
    sp = np.sqrt((5 * anti.var(ddof=1) + 5 * hebb.var(ddof=1)) / 10)
    assert d.cohens_d == pytest.approx((anti.mean() - hebb.mean()) / sp)
    assert d.n_anti == 6 and d.n_hebb == 6  # eta = 0 rows dropped
    welch = stats.ttest_ind(anti, hebb, equal_var=False)
    assert d.welch_p == pytest.approx(welch.pvalue) and d.welch_t == pytest.approx(welch.statistic)
    # the row bootstrap, by hand: A rows and H rows resampled independently (the A rows
    # of every resample drawn first, then the H rows)
    rng = np.random.default_rng(7)
    ia = rng.integers(0, 6, size=(2000, 6), dtype=np.int32)
    ih = rng.integers(0, 6, size=(2000, 6), dtype=np.int32)
    boot = []
    for a, h in zip(anti[ia], hebb[ih], strict=True):
        s = np.sqrt((5 * a.var(ddof=1) + 5 * h.var(ddof=1)) / 10)
        boot.append(0.0 if s == 0 else (a.mean() - h.mean()) / s)
    assert (d.d_ci_low, d.d_ci_high) == pytest.approx(tuple(np.quantile(boot, [0.025, 0.975])))
    # the network-cluster CI (extra column) is another interval
    assert d.d_ci_low_networks != pytest.approx(d.d_ci_low)
    big = A.cohens_d(means_frame(rows), n_boot=100, max_rows=5).iloc[0]  # too many rows
    assert math.isnan(big.d_ci_low) and big.cohens_d == pytest.approx(d.cohens_d)


def test_harm_thresholds_and_worst_cell():
    gains = {(-0.01, 0.0): -5.0, (-0.01, 0.01): -5.01, (0.01, 0.0): -25.0, (0.01, 0.01): -25.5}
    gains |= {(0.0, 0.0): -100.0}  # eta = 0 rows do not count (and are 0 in real sweeps)
    h = A.harm(means_frame(grid_rows(1, "high_mid", 400.0, gains))).iloc[0]
    assert h.n_plastic_pairs == 4
    assert h.harm_rate == 0.75  # -5 is not below -5 (delta fitness -0.01)
    assert h.severe_harm_rate == 0.25  # only -25.5 < -25
    assert (h.worst_eta, h.worst_decay, h.worst_gain) == (0.01, 0.01, -25.5)
    assert h.normalised_harm == pytest.approx(-25.5 / 500)


def test_capture_per_network_with_zero_headroom():
    g = A.capture_gain([10.0, 0.0, 5.0, -20.0, 3.0], [400.0, 500.0, 500.0, 200.0, 0.0])
    assert g[0] == pytest.approx(0.1) and g[1] == 0.0
    assert g[2] == pytest.approx(5.0 / 1e-6)  # headroom clipped to 1e-6, not a division by 0
    assert g[3] == pytest.approx(-20 / (200 - 8))  # losses over the room above the floor
    assert g[4] == pytest.approx(3 / (500 - 8 - 1e-6))  # baseline below the floor clipped
    rows = grid_rows(1, "perfect", 500.0, {(0.0, 0.0): 0.0, (-0.01, 0.0): 0.0})
    rows += grid_rows(2, "perfect", 480.0, {(0.0, 0.0): 0.0, (-0.01, 0.0): 10.0})
    c = A.capture(means_frame(rows)).iloc[0]
    assert c.capture == pytest.approx((0 + 10 / 20) / 2)  # the b = 500 network counts as 0


def test_kruskal_uses_plastic_rows_only():
    rows = []
    for net in range(4):
        gains = {
            (e, d): 10 * e * 100 + d * 100 + net for e in (-0.02, -0.01, 0.01) for d in (0.0, 0.01)
        }
        rows += grid_rows(net, "high_mid", 400.0, gains)
    base = A.kruskal_table(means_frame(rows)).iloc[0]
    for net in range(4):
        rows += grid_rows(net, "high_mid", 400.0, {(0.0, 0.0): 0.0, (0.0, 0.01): 0.0})
    with_zero = A.kruskal_table(means_frame(rows)).iloc[0]
    assert with_zero.eps2_eta == base.eps2_eta and with_zero.n_pairs == base.n_pairs == 24
    gain = np.array([r["gain"] for r in rows if r["eta"] != 0])
    etas = np.array([r["eta"] for r in rows if r["eta"] != 0])
    h = stats.kruskal(*[gain[etas == v] for v in np.unique(etas)]).statistic
    assert base.eps2_eta == pytest.approx(h / 23)


def test_transitions_regroup_and_use_plastic_rows():
    # network 1: pool high_mid, but its sweep baseline 340 is low_mid; eta = 0 best of all
    rows = grid_rows(
        1, "high_mid", 340.0, {(0.0, 0.0): 0.0, (-0.01, 0.0): -20.0, (0.01, 0.0): 15.0}
    )
    # network 2: perfect, demoted by its best eta != 0 row; network 3: 460 + 15 -> perfect
    rows += grid_rows(
        2, "perfect", 480.0, {(0.0, 0.0): 0.0, (-0.01, 0.0): -30.0, (0.01, 0.0): -40.0}
    )
    rows += grid_rows(
        3, "near_perfect", 460.0, {(0.0, 0.0): 0.0, (-0.01, 0.0): 15.0, (0.01, 0.0): 1.0}
    )
    t = A.transitions(means_frame(rows))
    o = t[t.kind == "oracle"].set_index(["from_stratum", "to_stratum"])
    assert o.loc[("low_mid", "high_mid"), "count"] == 1  # 340 + 15 = 355
    assert o.loc[("perfect", "near_perfect"), "count"] == 1  # 480 - 30 = 450
    assert o.loc[("near_perfect", "perfect"), "count"] == 1  # 475 is Perfect
    assert o.loc[("perfect", "near_perfect"), "fraction"] == 1.0
    assert o.loc[("weak", "weak"), "fraction"] == 0.0  # empty From row
    f = t[t.kind == "best_fixed"].set_index(["from_stratum", "to_stratum"])["count"]
    # per pool stratum the best eta != 0 cell: high_mid (0.01), perfect (-0.01), np (-0.01)
    assert f[("low_mid", "high_mid")] == 1 and f[("perfect", "near_perfect")] == 1
    assert f[("near_perfect", "perfect")] == 1 and f.sum() == 3


def ns_rows(
    net, stratum, gains2: dict, base=(180.0, 150.0), gains1=None, dw=None, protocol="always"
):
    """Rows of a non-stationary sweep: phase-2 gains per point (phase-1 gains 0 unless
    given), baseline phase rewards ``base``."""
    out = []
    for (e, d), g2 in gains2.items():
        g1 = 0.0 if gains1 is None else gains1[(e, d)]
        r = {
            "network_id": net,
            "stratum": stratum,
            "eta": e,
            "decay": d,
            "gain": g1 + g2,
            "baseline": sum(base),
            "baseline_phase1": base[0],
            "baseline_phase2": base[1],
            "gain_phase1": g1,
            "gain_phase2": g2,
            "dw_phase1": 0.0 if e == 0 else 1e-3 * (net + 1),
            "dw_phase2": 0.0 if e == 0 else (dw or {}).get((e, d), 2e-3 * (net + 1)),
            "protocol": protocol,
        }
        out.append(r)
    return out


GRID22 = [(e, d) for e in (-0.1, -0.01, 0.0, 0.01) for d in (0.0, 0.01)]


def test_nonstationary_tables_on_a_hand_made_sweep():
    g = {p: 0.0 for p in GRID22}
    rows = ns_rows(
        1, "high_mid", {**g, (-0.1, 0.01): 30.0, (-0.01, 0.01): 30.0}, base=(199.0, 301.0)
    )
    rows += ns_rows(2, "high_mid", {**g, (0.01, 0.01): -4.0, (-0.1, 0.01): -1.0}, base=(150.0, 0.0))
    f = means_frame(rows, switch=200, variant="heavy_pole")
    d = NS.disruption(f).iloc[0]
    assert d.phase1_mean == pytest.approx(174.5) and d.phase2_mean == pytest.approx(150.5)
    assert d.phase1_share == pytest.approx(174.5 / 199) and d.phase2_share == pytest.approx(
        150.5 / 301
    )
    assert d.survival_rate == 0.5 and d.phase2_std == pytest.approx(150.5)  # population SD
    nets = NS.phase2_networks(f).set_index("network_id")
    assert nets.loc[1, "eta"] == -0.1  # tie at 30: the first row in file order
    assert nets.loc[2, ["eta", "gain_phase2"]].tolist() == [-0.01, 0.0]  # eta 0 excluded
    h = NS.phase2_helped(f).iloc[0]
    assert (h.n, h.helped, h.frac_helped, h.median_delta) == (2, 1, 0.5, 15.0)
    b = NS.best_eta(f).set_index("decay")  # cell means at 0.01: -0.1 14.5, -0.01 15
    assert b.loc[0.01, "best_eta"] == -0.01 and b.loc[0.01, "gain_phase2"] == pytest.approx(15)
    assert b.loc[0.0, "best_eta"] == -0.1  # all 0: the first eta ascending
    a = NS.plasticity_activity(f).iloc[0]
    assert a.n == 6 and a.phase1_active == 1.0
    assert a.dw_phase2_mean == pytest.approx(np.mean([4e-3] * 3 + [6e-3] * 3))
    c = NS.phase1_cost(f).iloc[0]
    assert (c.best_eta, c.net_total) == (-0.01, pytest.approx(15.0))
    assert NS.dw_vs_improvement(f).iloc[0].n == 2  # too few networks for a rho
    assert math.isnan(NS.dw_vs_improvement(f).iloc[0].spearman_rho)


def test_adaptation_premium_uses_both_full_grids():
    ns = means_frame(
        ns_rows(1, "high_mid", {(0.0, 0.0): 0.0, (-0.2, 0.01): 9.0})
        + ns_rows(2, "high_mid", {(0.0, 0.0): 0.0, (-0.2, 0.01): -3.0}),
        switch=200,
        variant="heavy_pole",
    )
    static = means_frame(
        grid_rows(1, "high_mid", 400.0, {(0.0, 0.0): 0.0, (0.4, 0.1): 12.0})  # not in ns
        + grid_rows(2, "high_mid", 400.0, {(0.0, 0.0): 0.0, (0.4, 0.1): -1.0})
    )
    per_net, prem = A.adaptation_premium(ns, static)
    assert per_net.set_index("network_id")["premium"].to_dict() == {1: -3.0, 2: 0.0}
    r = prem.iloc[0]
    assert (r.n_matched, r.static_oracle_mean, r.nonstat_oracle_mean) == (2, 6.0, 4.5)
    assert r.premium_std == 1.5 and math.isnan(r.wilcoxon_p)  # n < 10


def test_wilcoxon_with_ten_networks_is_scipys_default():
    ns_r, st_r = [], []
    prem = [3.0, -1.0, 0.0, 4.0, 5.0, -2.0, 6.0, 1.0, 2.5, 0.0, 7.0]
    for net, p in enumerate(prem):
        ns_r += ns_rows(net, "low_mid", {(0.0, 0.0): 0.0, (-0.1, 0.01): 10.0 + p})
        st_r += grid_rows(net, "low_mid", 250.0, {(0.0, 0.0): 0.0, (-0.1, 0.01): 10.0})
    _, t = A.adaptation_premium(means_frame(ns_r, 200, "heavy_pole"), means_frame(st_r))
    assert t.iloc[0].wilcoxon_p == pytest.approx(stats.wilcoxon(prem).pvalue)
    assert t.iloc[0].ttest_p == pytest.approx(stats.ttest_rel(np.add(prem, 10), [10.0] * 11).pvalue)


def test_off_on_retention_phase2_rules():
    al = ns_rows(1, "high_mid", {(0.0, 0.0): 0.0, (0.0, 0.01): 2.0, (-0.1, 0.01): 1.0})
    al += ns_rows(2, "high_mid", {(0.0, 0.0): 9.0, (0.0, 0.01): 0.0, (-0.1, 0.01): 6.0})
    oo = ns_rows(1, "high_mid", {(0.0, 0.01): 50.0, (-0.1, 0.01): -4.0}, protocol="off_on")
    oo += ns_rows(2, "high_mid", {(0.0, 0.01): 50.0, (-0.1, 0.01): 3.0}, protocol="off_on")
    r = A.off_on_retention(means_frame(oo, 200, "heavy_pole"), means_frame(al, 200, "heavy_pole"))
    r = r.iloc[0]
    # AO: the inert (0, 0.01) row counts, (0, 0) does not: 2 and 6; OO: eta != 0 only
    assert (r.always_oracle, r.off_on_oracle) == (4.0, -0.5)
    assert r.retention == pytest.approx(-0.5 / 4.0) and r.frac_off_on_positive == 0.5
    ao = A.always_on_oracle(means_frame(al, 200, "heavy_pole")).iloc[0]
    assert ao.always_oracle == 4.0


def test_dose_response_n4_spearman():
    rows = []
    for t, scale in ((100, 4.0), (200, 3.0), (300, 2.0), (400, 1.0)):
        for net in (1, 2):
            rows += [
                r | {"switch_step": t}
                for r in means_frame(
                    ns_rows(net, "high_mid", {(0.0, 0.01): 0.0, (-0.1, 0.01): scale * net}),
                    switch=t,
                    variant="heavy_pole",
                ).to_dict("records")
            ]
    gains, rho = A.dose_response(pd.DataFrame(rows))
    assert gains.duration.tolist() == [400, 300, 200, 100]
    assert gains.oracle_gain.tolist() == [6.0, 4.5, 3.0, 1.5]
    r = rho.iloc[0]
    assert r.rho == pytest.approx(1.0) and r.n_switch_steps == 4  # the paper's +1.0
    assert r.p_exact == pytest.approx(1 / 24)  # not scipy's degenerate 0
    assert A.exact_spearman_p([1, 2, 3, 4], [4, 3, 2, 1]) == pytest.approx(1 / 24)
    # rho 0.8: itself and the two other adjacent swaps, plus the identity (rho 1)
    assert A.exact_spearman_p([1, 2, 3, 4], [1, 3, 2, 4]) == pytest.approx(4 / 24)


def test_competence_over_valid_networks():
    dev = pd.DataFrame({"stratum": ["weak"] * 95 + ["low_mid"] * 5})
    rnd = pd.DataFrame(
        {
            "stratum": ["weak"] * 97 + ["perfect"] * 3 + [None] * 4,
            "valid": [True] * 98 + [False] * 2 + [False] * 4,
        }
    )
    t = A.competence_rates(dev, rnd).set_index("pool")
    assert t.loc["random", "n"] == 98 and t.loc["random", "n_invalid"] == 6
    assert t.loc["random", "n_competent"] == 1  # two perfect graphs were invalid
    assert t.loc["random", "competent_fraction"] == pytest.approx(1 / 98)
    assert t.loc["developmental", "ratio_vs_random"] == pytest.approx(0.05 / (1 / 98))


def test_split_half_is_unavailable_on_means_only_data(tmp_path):
    rows = grid_rows(1, "high_mid", 400.0, {(0.0, 0.0): 0.0, (-0.01, 0.0): 5.0})
    f = means_frame(rows)
    s = A.split_half(f).iloc[0]
    assert not s.cv_available and math.isnan(s.cv_transfer) and math.isnan(s.cv_oracle_gain)
    roles = {"unsolved": "imported"}
    m = A.analyze({"imported": f}, tmp_path, n_boot=20, figures=False, roles=roles)
    assert "imported.high_mid.cv_transfer" not in m and m["imported.high_mid.oracle_gain"] == 5
    report = (tmp_path / "report.md").read_text()
    assert "Unavailable: the sweep has no per-episode rewards." in report
    assert "Unavailable: the sweep has no per-episode lengths" in report  # not a failure


# ----------------------------------------------------------------------------- import


def _rnn_record(source, seed, eta, decay, baseline, plastic):
    return {
        "source_network_id": source,
        "random_seed": seed,
        "num_neurons": 10,
        "num_connections": 20,
        "eta": eta,
        "decay": decay,
        "baseline_reward": baseline,
        "plastic_reward": plastic,
        "delta_reward": plastic - baseline,
        "improved": plastic > baseline,
        "plastic_fitness": plastic / 500,
        "mean_abs_delta_per_step": 0.0 if eta == 0 else 1e-4,
    }


def test_random_rnn_jsonl_import(tmp_path):
    recs = [
        _rnn_record(7, 70, -0.01, 0.0, 300.0, 300.0),  # tie at 0: first row wins (file)
        _rnn_record(7, 70, 0.0, 0.0, 300.0, 300.0),
        _rnn_record(7, 70, 0.01, 0.0, 300.0, 250.0),
        _rnn_record(7, 71, 0.0, 0.0, 480.0, 480.0),
        _rnn_record(7, 71, 0.01, 0.0, 480.0, 490.0),
        _rnn_record(8, 70, -0.01, 0.0, 100.0, 90.0),
        _rnn_record(8, 70, 0.0, 0.0, 100.0, 100.0),
    ]
    src = tmp_path / "chunks"
    src.mkdir()
    with gzip.open(src / "chunk_10.jsonl.gz", "wt") as fh:  # natural order: 2 before 10
        fh.write("\n".join(json.dumps(r) for r in recs[5:]) + "\n")
    (src / "chunk_2.jsonl").write_text("\n".join(json.dumps(r) for r in recs[:5]) + "\n")
    rows, fmt = A.read_published(src)
    assert fmt == "random_rnn_jsonl" and len(rows) == 7
    assert rows.network_id.tolist() == [0, 0, 0, 1, 1, 2, 2]  # first appearance
    assert rows.stratum.tolist() == ["low_mid"] * 3 + ["perfect"] * 2 + ["weak"] * 2
    assert set(rows.source) == {"random"} and rows.graph_seed.tolist()[3] == 71
    out = tmp_path / "sweep"
    assert main(["sweep", f"import={src}", f"out={out}", "analyze=false"]) == 0
    p = A.load_sweep(out)
    s = A.oracle_summary(p).set_index(p.stratum.cat.categories[:0].tolist() or "stratum")
    assert s.loc["low_mid", "n_oracle_eta_neg_file"] == 1  # the T4a rule
    assert s.loc["low_mid", "n_oracle_eta_zero"] == 1  # the T18 rule
    assert s.loc["perfect", "n_oracle_eta_pos"] == 1
    bad = tmp_path / "bad.jsonl"
    bad.write_text('{"a": 1}\n')
    assert main(["sweep", f"import={bad}", f"out={tmp_path / 'x'}", "analyze=false"]) == 2
    pd.DataFrame({"a": [1]}).to_parquet(src / "chunk_3.parquet")
    with pytest.raises(ValueError, match="mixes"):
        A.read_published(src)


def test_static_parquet_import(tmp_path):
    df = pd.DataFrame(
        {
            "network_id": [5, 5, 6, 6],
            "stratum": ["high_mid"] * 2 + ["low_mid"] * 2,
            "eta": [0.0, -0.01, 0.0, -0.01],
            "decay": [0.0, 0.01, 0.0, 0.01],
            "baseline_avg_reward": [400.0, 400.0, 300.0, 300.0],
            "plastic_avg_reward": [400.0, 420.0, 300.0, 290.0],
            "delta_reward": [0.0, 20.0, 0.0, -10.0],
        }
    )
    df.to_parquet(tmp_path / "static.parquet")
    rows, fmt = A.read_published(tmp_path / "static.parquet")
    assert fmt == "static_parquet" and rows.variant.isna().all()
    p = A.prepare(rows)
    assert p.gain.tolist() == [0.0, 20.0, 0.0, -10.0] and set(p.condition) == {"static"}


# ----------------------------------------------------------------------------- compare


def test_generations_to_level_keeps_runs_that_never_reach():
    runs = [
        np.array([0.0, 0.8, 0.8, 0.8]),
        np.array([0.0, 0.8, 0.8, 0.8]),
        np.array([0.0, 0.0, 0.0, 0.8]),
        np.array([0.0, 0.0, 0.0, 0.0]),  # never
    ]
    assert C.generations_to_level(runs, 0.75) == 3  # m = 0, 0.4, 0.4, 0.8
    assert C.generations_to_level(runs[:3], 0.75) == 1  # what dropping the run would say
    assert C.generations_to_level([runs[3]], 0.75) == -1
    assert (
        C.generations_to_reach(runs[3], 0.75) == -1 and C.generations_to_reach(runs[2], 0.75) == 3
    )
    curves = {i: {"best_fitness": r} for i, r in enumerate(runs)}
    t = C.level_table(curves, {"A": [0, 1, 2, 3]}, 0.75).iloc[0]
    assert t.generations_to_level == 3 and t.runs_never_reaching == 1
    assert t.final_median == 0.8 and t.level_90pct == pytest.approx(0.72)
    assert t.convergence_gen_90pct == 3


def test_final_fitness_bonferroni_and_population_d():
    table = pd.DataFrame(
        {
            "condition": ["A"] * 3 + ["B"] * 3 + ["C"] * 3,
            "best_fitness": [1, 2, 3, 2, 3, 4, 0.5, 0.5, 0.5],
        }
    )
    t = C.final_fitness_tests(table).set_index(["a", "b"])
    ab = t.loc[("A", "B")]
    assert ab.p == pytest.approx(stats.mannwhitneyu([1, 2, 3], [2, 3, 4]).pvalue)
    assert ab.p_bonferroni == pytest.approx(min(1.0, 3 * ab.p))
    assert ab.cohens_d == pytest.approx(-1 / np.sqrt(2 / 3))  # ddof 0 SDs
    assert C.cohens_d_population([1.0, 1.0], [1.0, 1.0]) == 0.0
    ac = t.loc[("A", "C")]
    assert ac.cohens_d == pytest.approx(1.5 / np.sqrt((2 / 3) / 2))


def test_eta_sign_change_after_the_top_fitness():
    f = np.array([0.1, 0.5, 0.9, 0.9, 0.9])
    changed, flipped = C.sign_changed_after_top, C.sign_flipped_after_top
    stays = np.array([0.3, -0.1, -0.2, -0.05, -0.3])
    assert not changed(f, stays) and not flipped(f, stays)
    back = np.array([-0.1, -0.1, -0.2, 0.1, -0.2])  # flips and flips back: not changed
    assert not changed(f, back) and flipped(f, back)
    to_zero = np.array([-0.1, -0.1, -0.2, -0.2, 0.0])
    assert changed(f, to_zero) and flipped(f, to_zero)
    # changes before the top was first reached do not count
    early = np.array([0.1, -0.1, 0.2, 0.3, 0.1])
    assert not changed(f, early) and not flipped(f, early)
    curves = {
        "a1": {"best_fitness": f, "best_eta": np.zeros(5)},
        "a2": {"best_fitness": f, "best_eta": np.zeros(5)},
        "c1": {"best_fitness": f, "best_eta": np.array([0.1, 0.1, 0.1, -0.1, 0.1])},
        "c2": {"best_fitness": f, "best_eta": np.array([0.1, 0.1, 0.1, -0.1, -0.1])},
    }
    t = C.sign_change_table(curves, {"A": ["a1", "a2"], "C": ["c1", "c2"]}).set_index("condition")
    assert not t.loc["A", "has_eta"] and pd.isna(t.loc["A", "sign_changed"])
    assert t.loc["C", "sign_changed"] == 1 and t.loc["C", "sign_flipped"] == 2
    assert t.loc["C", "runs"] == 2


def test_published_runs_sign_changes_after_the_top():
    """On the golden CartPole C runs 000-004: the best eta's final sign differs from its
    sign at the first top generation in runs 001, 002 and 004 (run 002 ends at +0.5 after
    a negative start), and no run flips without changing."""
    records = [r for r in load_golden("ga_runs/ga_generations")
               if (r["task"], r["condition"]) == ("cartpole", "C")]  # fmt: skip
    changed, flipped = [], []
    for run in range(5):
        rows = sorted((r for r in records if r["run"] == run), key=lambda r: r["generation"])
        f = np.array([r["best_fitness"] for r in rows])
        e = np.array([r["best_eta"] for r in rows])
        changed.append(C.sign_changed_after_top(f, e))
        flipped.append(C.sign_flipped_after_top(f, e))
    assert changed == [False, True, True, False, True]
    assert flipped == changed


def test_eta_trajectory_percentiles():
    curves = {k: {"best_eta": np.array(v), "mean_eta": np.array(v) / 2} for k, v in
              {"r1": [0.1, -0.1], "r2": [0.3, -0.2], "r3": [0.2, -0.3]}.items()}  # fmt: skip
    t = C.eta_trajectory(curves, ["r1", "r2", "r3"])
    assert t.best_eta_median.tolist() == pytest.approx([0.2, -0.2])
    assert t.best_eta_q25.tolist() == pytest.approx([0.15, -0.25])
    assert t.mean_eta_q75.tolist() == pytest.approx([0.125, -0.075])


# ----------------------------------------------------------------------------- real runs


def test_small_nonstationary_sweeps_report_the_new_tables(tmp_path):
    """A real pool (published genomes), real non-stationary / static / OFF->ON sweeps, and
    ``analyze`` with roles: the report carries the new tables."""
    picks = []
    networks = load_golden("cartpole_networks")
    for s in STRATA4:
        picks += [r for r in networks if r["stratum"] == s][:1]
    lines = [
        json.dumps({k: r[k] for k in ("network_id", "seed", "genome", "pool_eval_seeds")})
        for r in picks
    ]
    (tmp_path / "nets.jsonl").write_text("\n".join(lines) + "\n")
    pool = tmp_path / "pool"
    assert main(["pool", f"input={tmp_path / 'nets.jsonl'}", "executor=serial", f"out={pool}"]) == 0
    uri = f"sqlite:///{tmp_path / 'mlflow.db'}"
    common = [
        "executor=serial",
        "chunk=4",
        "grid.eta=[-0.05,0.0,0.05]",
        "grid.decay=[0.0,0.01]",
        "seeds=[42,43,44,45]",
        f"pool={pool}",
        f"tracking_uri={uri}",
        "analyze=false",
    ]
    for study, out in (
        ("nonstationary_heavy_pole", "ns"),
        ("static_22", "st"),
        ("off_on_heavy_pole", "oo"),
    ):
        assert main(["sweep", f"study={study}", *common, f"out={tmp_path / out}"]) == 0
    roles = "roles={static:st,nonstationary:ns,off_on:oo,always:ns}"
    sweeps = f"sweep=[{tmp_path / 'ns'},{tmp_path / 'st'},{tmp_path / 'oo'}]"
    args = ["analyze", sweeps, roles, f"out={tmp_path / 'an'}", f"tracking_uri={uri}", "n_boot=100"]
    assert main(args) == 0
    report = (tmp_path / "an" / "report.md").read_text()
    for title in (
        "Split-half cross-validation (advantage kept)",
        "Harm (η ≠ 0 rows",
        "Ceiling-corrected capture",
        "Stratum transitions",
        "Non-stationary: disruption",
        "Non-stationary: phase-2 % helped",
        "Non-stationary: phase-1 cost",
        "Adaptation premium (non-stationary oracle minus static oracle, full grids)",
        "OFF→ON retention (phase-2 oracles)",
        "Notes: how the published numbers were computed",
    ):
        assert title in report, title
    figures = {p.name for p in (tmp_path / "an" / "figures").glob("*.png")}
    assert {"summary_ns.png", "off_on_retention.png", "adaptation_premium.png"} <= figures
    assert {"phase2_ns.png", "transitions_st.png"} <= figures
    st = pd.read_csv(tmp_path / "an" / "tables" / "strata.csv")
    assert st["cv_available"].all() and st["cv_n_networks"].notna().all()
    prem = pd.read_csv(tmp_path / "an" / "tables" / "adaptation_premium.csv")
    assert set(prem.columns) >= {"premium_mean", "premium_std", "ttest_p", "wilcoxon_p"}
    # the disruption from the raw rows: baseline phase-2 reward = total - phase 1
    raw = pd.read_parquet(tmp_path / "ns")
    eta0 = raw[raw.eta == 0]
    phase2 = [
        np.mean(np.subtract(t, p1))
        for t, p1 in zip(eta0.baseline_rewards, eta0.baseline_phase1_rewards, strict=True)
    ]
    dis = pd.read_csv(tmp_path / "an" / "tables" / "disruption.csv")
    dis = dis[dis.sweep == "ns"]
    assert dis.phase2_mean.mean() == pytest.approx(
        pd.Series(phase2).groupby(eta0.stratum.to_numpy()).mean().mean()
    )


def test_small_campaign_compare_reports_the_new_tables(tmp_path):
    uri = f"sqlite:///{tmp_path / 'mlflow.db'}"
    common = [f"tracking_uri={uri}", f"out={tmp_path / 'out'}"]
    assert main(
        ["campaign", "campaign=cartpole", "seeds=[1000]", "ga.population=10", "ga.generations=2",
         "executor=serial", "progress=false", "compare=false", f"artifact_root={tmp_path / 'art'}",
         *common]
    ) == 0  # fmt: skip
    out = tmp_path / "report"
    assert main(["compare", "experiment=cartpole_10x10", f"tracking_uri={uri}", f"out={out}"]) == 0
    report = (out / "report.md").read_text()
    for title in (
        "Final fitness: Mann-Whitney U per pair, Bonferroni, Cohen's d",
        "Generations to reach a fitness level",
        "Sign of the best η after the top fitness was first reached",
        "η trajectory (condition C)",
        "binomial sign test",
    ):
        assert title in report, title
    assert "| A | 1 | n/a |" in report
    levels = pd.read_csv(out / "generations_to_level.csv")
    assert set(levels.columns) >= {
        "generations_to_level",
        "runs_never_reaching",
        "convergence_gen_90pct",
    }
    tests = pd.read_csv(out / "final_fitness_tests.csv")
    assert len(tests) == 3 and (tests.p_bonferroni >= tests.p).all()
