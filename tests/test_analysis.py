"""Statistics and figures of runs.analysis on small sweeps with answers known by
construction."""

from __future__ import annotations

import math

import matplotlib.image as mpimg
import numpy as np
import pandas as pd
import pyarrow as pa
import pytest
from morphoplast.runs import analysis as A
from morphoplast.runs.analysis import figures as F
from morphoplast.runs.schema import POOL_SCHEMA, SWEEP_SCHEMA
from scipy import stats

GRID = [(-0.01, 0.0), (-0.01, 0.01), (0.0, 0.0), (0.0, 0.01), (0.01, 0.0), (0.01, 0.01)]
BASE = {1: 300.0, 2: 400.0, 3: 420.0}
# per-episode gains (4 episodes) of networks 1..3 (high_mid) at the six grid points
EPISODE_GAINS = {
    1: [[20, 0, 20, 0], [0, 40, 0, 40], [0] * 4, [0] * 4, [-5] * 4, [-30] * 4],
    2: [[30] * 4, [5] * 4, [0] * 4, [0] * 4, [50, 30, 50, 30], [-10] * 4],
    3: [[-10] * 4, [15] * 4, [0] * 4, [0] * 4, [-20] * 4, [0] * 4],
}


def rows_for(
    net,
    stratum,
    base,
    gains,
    grid=GRID,
    variant=None,
    switch=None,
    protocol="always",
    lengths=None,
    dw=None,
):
    out = []
    for (eta, decay), g in zip(grid, gains, strict=True):
        g = np.asarray(g, dtype=float)
        row = {
            "network_id": net,
            "stratum": stratum,
            "eta": eta,
            "decay": decay,
            "rewards": list(base + g),
            "baseline_rewards": [base] * len(g),
            "variant": variant,
            "switch_step": switch,
            "protocol": protocol,
            "source": "morphonas",
        }
        if switch is not None:  # phase 1 earns 100 frozen and plastic: the gain is phase 2's
            row["baseline_phase1_rewards"] = row["phase1_rewards"] = [100.0] * len(g)
            row["phase2_rewards"] = list(base + g - 100.0)
        if lengths is not None:
            row["lengths"], row["baseline_lengths"] = lengths
        if dw is not None:
            row["phase1_mean_abs_dw"], row["phase2_mean_abs_dw"] = dw(eta)
        out.append(row)
    return out


def frame(rows) -> pd.DataFrame:
    """A sweep frame with every SWEEP_SCHEMA column, as read_parquet returns it."""
    cols = {f.name: [r.get(f.name) for r in rows] for f in SWEEP_SCHEMA}
    return pa.Table.from_pydict(cols, schema=SWEEP_SCHEMA).to_pandas()


def base_rows():
    rows = []
    for net, g in EPISODE_GAINS.items():
        rows += rows_for(net, "high_mid", BASE[net], g)
    return rows


@pytest.fixture
def sweep():
    rows = base_rows()
    rows += rows_for(4, "perfect", 500.0, [[0] * 4] * 6)  # all gains zero
    rows += rows_for(
        5, "low_mid", 250.0, [[5] * 4, [7] * 4, [0] * 4, [0] * 4, [-1, -3, -1, -3], [1] * 4]
    )  # one network
    # listed out of grid order and strata out of spec order: results must not depend on it
    return frame(rows[::-1])


def one(table, **where):
    m = np.ones(len(table), bool)
    for k, v in where.items():
        m &= (table[k].astype(str) == str(v)).to_numpy()
    assert m.sum() == 1, (where, m.sum())
    return table[m].iloc[0]


# ----------------------------------------------------------------------------- per sweep


def test_prepare_gains_and_halves(sweep):
    p = A.prepare(sweep)
    r = p[(p.network_id == 1) & (p.eta == -0.01) & (p.decay == 0.01)].iloc[0]
    assert r.gain == 20 and r.gain_odd == 0 and r.gain_even == 40
    assert r.baseline == 300 and r.reward == 320 and r.n_episodes == 4
    assert set(p.condition.astype(str)) == {"static"}
    assert len(p) == 30 and A.prepare(p) is p


def test_network_oracle_points(sweep):
    n = A.network_table(sweep).set_index("network_id")
    assert n.loc[[1, 2, 3], "oracle_gain"].tolist() == [20, 40, 15]
    assert n.loc[1, ["oracle_eta", "oracle_decay"]].tolist() == [-0.01, 0.01]
    assert n.loc[2, ["oracle_eta", "oracle_decay"]].tolist() == [0.01, 0.0]
    assert n.loc[2, "oracle_reward"] == 440
    # all six points tie at 0: the first row in file order (the frame is reversed), and
    # the oracle sign is 0 (an eta = 0 point attains the maximum: T18)
    assert n.loc[4, ["oracle_eta", "oracle_decay", "oracle_gain"]].tolist() == [0.01, 0.01, 0]
    assert n.loc[4, "oracle_sign"] == 0 and n.loc[4, "oracle_sign_file"] == 1
    assert n.loc[1, "oracle_sign"] == -1 and n.loc[2, "oracle_sign"] == 1
    # the eta != 0 oracle
    assert n.loc[1, ["plastic_oracle_gain", "plastic_oracle_baseline"]].tolist() == [20, 300]
    # odd-episode choice: network 1 picks (-0.01, 0) (odd gain 20) and scores 0 on even
    assert n.loc[1, ["cv_eta", "cv_decay", "cv_gain"]].tolist() == [-0.01, 0.0, 0.0]
    assert n.loc[2, ["cv_eta", "cv_gain"]].tolist() == [0.01, 30.0]
    assert n.loc[3, "cv_gain"] == 15
    # the oracle row points back at the raw frame's row
    assert sweep.iloc[n.loc[2, "oracle_row"]]["eta"] == 0.01


def test_oracle_fixed_regret(sweep):
    t = A.stratum_table(sweep, n_boot=50)
    assert t.stratum.astype(str).tolist() == ["low_mid", "high_mid", "perfect"]
    h = one(t, stratum="high_mid")
    assert h.n_networks == 3 and h.oracle_gain == pytest.approx(25.0)
    assert h.frac_improved == 1.0
    assert h.frac_oracle_eta_neg == pytest.approx(2 / 3)
    assert h.frac_oracle_eta_pos == pytest.approx(1 / 3)
    assert (h.best_fixed_eta, h.best_fixed_decay) == (-0.01, 0.01)
    assert h.best_fixed_gain == pytest.approx(40 / 3)
    assert bool(h.best_fixed_plastic)
    assert h.regret == pytest.approx(1 - (40 / 3) / 25)
    p = one(t, stratum="perfect")  # every gain zero: regret "---", d = 0 (pooled SD 0)
    assert p.oracle_gain == 0 and p.frac_improved == 0 and math.isnan(p.regret)
    assert p.cohens_d == 0 and math.isnan(p.eps2_eta) and math.isnan(p.eps2_decay)
    assert p.harm_rate == 0 and p.normalised_harm == 0
    assert p.capture == 0  # no gain (and no headroom at 500) counts as 0
    low = one(t, stratum="low_mid")
    assert low.n_networks == 1 and low.oracle_gain == 7 and low.regret == 0.0


def test_regret_edge_cases():
    assert A.regret(5.0, 10.0) == 0.5
    assert math.isnan(A.regret(0.0, 0.0))  # the paper's "---"
    assert math.isnan(A.regret(-1.0, -2.0))
    assert math.isnan(A.regret(np.nan, 3.0))
    r = A.regret(np.array([2.0, 0.0]), np.array([4.0, -1.0]))
    assert r[0] == 0.5 and math.isnan(r[1])


def test_split_half(sweep):
    s = one(A.split_half(sweep), stratum="high_mid")
    assert s.cv_oracle_gain == pytest.approx((0 + 30 + 15) / 3)
    # odd-half point means: (-0.01, 0) 40/3 > (0.01, 0) 25/3 > (-0.01, 0.01) 20/3
    assert (s.cv_fixed_eta, s.cv_fixed_decay) == (-0.01, 0.0)
    assert s.cv_fixed_gain == pytest.approx((0 + 30 - 10) / 3)
    assert s.cv_regret == pytest.approx(1 - (20 / 3) / 15)
    assert s.advantage == pytest.approx(25 - 40 / 3)
    assert s.cv_advantage_share == pytest.approx((15 - 20 / 3) / (25 - 40 / 3))
    # advantage kept: even-half gains at the odd-half choices over the even-half maxima
    assert s.cv_n_networks == 3 and bool(s.cv_available)
    assert s.cv_transfer == pytest.approx((0 + 30 + 15) / (40 + 30 + 15))
    assert s.cv_noise == pytest.approx(1 - s.cv_transfer)
    p = one(A.split_half(sweep), stratum="perfect")  # no network with O > 0
    assert math.isnan(p.cv_advantage_share) and math.isnan(p.cv_regret)
    assert p.cv_n_networks == 0 and math.isnan(p.cv_transfer)


def test_harm(sweep):
    h = one(A.harm(sweep, scale=500.0), stratum="high_mid")
    assert h.n_plastic_pairs == 12
    # gains -5, -30, -10, -10, -20 are negative; -5 is not below -5 (delta fitness -0.01)
    assert h.harm_rate == pytest.approx(4 / 12)
    assert h.severe_harm_rate == pytest.approx(1 / 12)  # only -30 < -25
    assert (h.worst_eta, h.worst_decay) == (0.01, 0.01)
    assert h.worst_gain == pytest.approx(-40 / 3)
    assert h.normalised_harm == pytest.approx(-40 / 3 / 500)
    low = one(A.harm(sweep), stratum="low_mid")
    assert low.harm_rate == 0 and low.worst_gain == -2 and low.worst_eta == 0.01


def test_point_gains(sweep):
    pts = A.point_gains(sweep)
    c = one(pts, stratum="high_mid", eta=-0.01, decay=0.0)
    assert c.mean_gain == pytest.approx(10.0)
    assert c.mean_gain_odd == pytest.approx(40 / 3)
    assert c.mean_gain_even == pytest.approx(20 / 3)
    assert c.frac_harmed == pytest.approx(1 / 3) and c.n_networks == 3
    assert not bool(one(pts, stratum="high_mid", eta=0.0, decay=0.0).plastic)


def test_cohens_d(sweep):
    d = A.cohens_d(sweep, n_boot=200, seed=3)
    h = one(d, stratum="high_mid")
    anti = np.array([10, 20, 30, 5, -10, 15], float)
    hebb = np.array([-5, -30, 40, -10, -20, 0], float)
    pooled = ((5 * anti.var(ddof=1)) + 5 * hebb.var(ddof=1)) / 10
    assert h.cohens_d == pytest.approx((anti.mean() - hebb.mean()) / np.sqrt(pooled))
    assert h.cohens_d > 0  # anti-Hebbian better by construction
    assert h.n_anti == 6 and h.n_hebb == 6
    assert h.welch_p == pytest.approx(stats.ttest_ind(anti, hebb, equal_var=False).pvalue)
    assert h.mw_p == pytest.approx(stats.mannwhitneyu(anti, hebb).pvalue)  # extra column
    assert h.d_ci_low <= h.cohens_d <= h.d_ci_high and h.d_ci_low < h.d_ci_high
    assert h.d_ci_low_networks < h.d_ci_high_networks
    again = one(A.cohens_d(sweep, n_boot=200, seed=3), stratum="high_mid")
    assert (again.d_ci_low, again.d_ci_high) == (h.d_ci_low, h.d_ci_high)
    low = one(d, stratum="low_mid")  # one network: rows resample, networks cannot
    assert low.cohens_d > 0 and low.d_ci_low < low.d_ci_high
    assert math.isnan(low.d_ci_low_networks) and math.isnan(low.d_ci_high_networks)


def test_cohens_d_sign_and_identical_networks():
    # Hebbian better; every network identical, so any resample is the same data: CI = d
    rows = []
    for net in range(4):
        rows += rows_for(
            net,
            "near_perfect",
            460.0,
            [[-8, -6, -8, -6], [-4] * 4, [0] * 4, [0] * 4, [3] * 4, [5, 1, 5, 1]],
        )
    h = one(A.cohens_d(frame(rows), n_boot=100), stratum="near_perfect")
    h_ci = (h.d_ci_low_networks, h.d_ci_high_networks)  # the cluster bootstrap
    anti = np.concatenate([[-7.0, -4.0]] * 4)
    hebb = np.concatenate([[3.0, 3.0]] * 4)
    pooled = (7 * anti.var(ddof=1) + 7 * hebb.var(ddof=1)) / 14
    assert h.cohens_d == pytest.approx((anti.mean() - hebb.mean()) / np.sqrt(pooled))
    assert h.cohens_d < 0
    assert h_ci == pytest.approx((h.cohens_d, h.cohens_d))
    assert h.d_ci_low < h.cohens_d < h.d_ci_high  # rows resampled independently


def test_kruskal_eta_beats_decay():
    # gains depend on eta strongly and on decay weakly
    grid = [(e, l) for e in (-0.02, -0.01, 0.01, 0.02) for l in (0.0, 0.01)]
    rows = []
    for net in range(5):
        gains = [[100 * e * 1000 + l * 100 + net] * 2 for e, l in grid]
        rows += rows_for(net, "high_mid", 400.0, gains, grid=grid)
    k = one(A.kruskal_table(frame(rows)), stratum="high_mid")
    gain = np.array([100 * e * 1000 + l * 100 + net for net in range(5) for e, l in grid])
    etas = np.array([e for _ in range(5) for e, _l in grid])
    decs = np.array([l for _ in range(5) for _e, l in grid])
    h_eta = stats.kruskal(*[gain[etas == v] for v in np.unique(etas)]).statistic
    h_dec = stats.kruskal(*[gain[decs == v] for v in np.unique(decs)]).statistic
    assert k.n_pairs == 40 and k.n_eta_levels == 4 and k.n_decay_levels == 2
    assert k.kw_eta_H == pytest.approx(h_eta)
    assert k.eps2_eta == pytest.approx(h_eta / 39)
    assert k.eps2_decay == pytest.approx(h_dec / 39)
    assert k.eps2_eta > 0.8 > 0.05 > k.eps2_decay


def test_capture_and_transitions(sweep):
    c = one(A.capture(sweep, ceiling=500.0), stratum="high_mid")
    assert c.mean_headroom == pytest.approx((200 + 100 + 80) / 3)
    # each network's gain over its own headroom: 20/200, 40/100, 15/80
    assert c.capture == pytest.approx((20 / 200 + 40 / 100 + 15 / 80) / 3)
    t = A.transitions(sweep).set_index(["kind", "from_stratum", "to_stratum"])["count"]
    # eta != 0 oracles; From = the row's own baseline (network 1 at 300 is low_mid)
    assert t["oracle", "low_mid", "low_mid"] == 2 and t["oracle", "high_mid", "high_mid"] == 2
    assert t["oracle", "perfect", "perfect"] == 1 and t["oracle"].sum() == 5
    # Acrobot: ceiling -75, floor -500
    acro = frame(rows_for(9, "high_mid", -250.0, [[0] * 2, [50] * 2], grid=GRID[2:4]))
    c0 = one(A.capture(acro, ceiling=-75.0, floor=-500.0), stratum="high_mid")
    assert c0.capture == pytest.approx(50 / 175)


def test_missing_strata_and_eta_distribution(sweep):
    d = A.oracle_eta_distribution(sweep)
    assert set(d.stratum.astype(str)) == {"low_mid", "high_mid", "perfect"}
    h = d[d.stratum.astype(str) == "high_mid"].set_index("eta")
    assert h.loc[-0.01, "n_networks"] == 2 and h.loc[0.01, "fraction"] == pytest.approx(1 / 3)
    p = d[d.stratum.astype(str) == "perfect"].iloc[0]
    assert p.n_improved == 0 and math.isnan(p.fraction_improved)
    s = one(A.oracle_summary(sweep), stratum="perfect")  # no gain anywhere: eta = 0 (T18)
    assert s.frac_oracle_eta_neg == 0.0 and s.frac_oracle_eta_zero == 1.0
    assert s.n_oracle_eta_neg_improved == 0 and s.n_oracle_eta_pos_file == 1


# ----------------------------------------------------------------------------- across sweeps


def dw_rule(eta):
    # episodes 0, 1 reach phase 2 (length >= 200): dw 1 then 2; episode 2 ends at 150
    if eta == 0:
        return [0.0] * 3, [0.0] * 3
    return [1.0, 1.0, 7.0], [2.0, 2.0, 0.0]


def ns_frame(oracle_gains, variant="heavy_pole", switch=200, protocol="always", extra_point=True):
    rows = []
    for net, og in oracle_gains.items():
        gains = [[og] * 3, [og - 1] * 3, [0] * 3, [0] * 3, [-3] * 3, [-4] * 3]
        rows += rows_for(
            net,
            "high_mid",
            BASE[net],
            gains,
            variant=variant,
            switch=switch,
            protocol=protocol,
            lengths=([500, 200, 150], [500, 500, 500]),
            dw=dw_rule,
        )
        if extra_point:  # not in the static sweep: must not count for the premium
            rows += rows_for(
                net,
                "high_mid",
                BASE[net],
                [[999] * 3],
                grid=[(-0.2, 0.0)],
                variant=variant,
                switch=switch,
                protocol=protocol,
                lengths=([500, 200, 150], [500] * 3),
                dw=dw_rule,
            )
    return frame(rows)


def test_adaptation_premium_and_weight_change():
    static = frame(base_rows())  # oracle gains 20, 40, 15
    per_net, prem = A.adaptation_premium(ns_frame({1: 30, 2: 40, 3: 20}, extra_point=False), static)
    assert per_net.set_index("network_id")["premium"].to_dict() == {1: 10, 2: 0, 3: 5}
    r = one(prem, stratum="high_mid")
    assert r.condition == "heavy_pole_s200" and r.n_matched == 3
    assert r.premium_mean == pytest.approx(5.0) and r.premium_median == 5.0
    assert r.premium_std == pytest.approx(np.std([10.0, 0.0, 5.0]))  # population SD
    assert r.frac_premium_positive == pytest.approx(2 / 3)
    assert r.ttest_p == pytest.approx(stats.ttest_rel([30, 40, 20], [20, 40, 15]).pvalue)
    assert math.isnan(r.wilcoxon_p)  # fewer than 10 networks
    # every non-stationary point counts, also one the static sweep lacks
    ns = ns_frame({1: 30, 2: 40, 3: 20})
    per_net, _ = A.adaptation_premium(ns, static)
    assert per_net.set_index("network_id")["premium"].to_dict() == {1: 979, 2: 959, 3: 984}
    w = one(A.weight_change_ratio(ns), stratum="high_mid")
    assert w.dw_ratio == pytest.approx(2.0)  # the episode ending at 150 is left out
    assert w.mean_dw_phase1 == 1.0 and w.n_episodes == 3 * 5 * 2
    # no difference at all: premium 0, p undefined
    # no network in common: empty tables, not an error
    other = ns_frame({1: 30}).assign(network_id=99)
    nets, none = A.adaptation_premium(other, static)
    assert nets.empty and none.empty
    _, same = A.adaptation_premium(static, static)
    s = one(same, stratum="high_mid")
    assert s.premium_mean == 0 and math.isnan(s.wilcoxon_p) and math.isnan(s.ttest_p)


def test_off_on_retention():
    always = ns_frame({1: 30, 2: 40, 3: 20}, extra_point=False)
    off_on = ns_frame({1: 15, 2: 30, 3: 0}, protocol="off_on", extra_point=False)
    other = ns_frame({1: 1, 2: 1, 3: 1}, variant="gravity_2x", extra_point=False)
    r = A.off_on_retention(off_on, pd.concat([always, other], ignore_index=True))
    assert len(r) == 1
    r = r.iloc[0]
    assert (r.variant, r.switch_step, str(r.stratum)) == ("heavy_pole", 200, "high_mid")
    assert r.off_on_oracle == pytest.approx(15) and r.always_oracle == pytest.approx(30)
    assert r.retention == pytest.approx(0.5)
    assert r.frac_off_on_positive == pytest.approx(2 / 3) and r.frac_always_positive == 1.0


def dose_frame():
    rows = []
    for switch, scale in ((100, 1.0), (200, 2.0), (300, 4.0)):
        for net in (1, 2, 3):
            gains = [[scale * net] * 2, [0] * 2, [0] * 2, [0] * 2, [-1] * 2, [-1] * 2]
            rows += rows_for(net, "high_mid", 400.0, gains, variant="heavy_pole", switch=switch)
        rows += rows_for(
            7,
            "perfect",
            490.0,
            [[10.0 / scale] * 2] + [[0] * 2] * 5,
            variant="heavy_pole",
            switch=switch,
        )
    return frame(rows)


def test_dose_response_monotone():
    gains, rho = A.dose_response(dose_frame())
    g = gains[gains.stratum.astype(str) == "high_mid"]
    assert g.switch_step.tolist() == [100, 200, 300]
    assert g.oracle_gain.tolist() == pytest.approx([2.0, 4.0, 8.0])
    assert g.duration.tolist() == [400, 300, 200]
    h = one(rho, stratum="high_mid")  # against the post-switch duration, not the switch
    assert h.rho == pytest.approx(-1.0) and h.n_switch_steps == 3
    assert h.p_exact == pytest.approx(1 / 6)  # one of 3! orderings
    assert h.rho_networks < -0.5
    assert one(rho, stratum="perfect").rho == pytest.approx(1.0)


def test_competence_rates():
    dev = pd.DataFrame(
        {"stratum": ["weak"] * 95 + ["low_mid"] * 3 + ["perfect"] * 2, "source": "morphonas"}
    )
    rnd = pd.DataFrame({"stratum": ["weak"] * 994 + ["high_mid"] * 6, "source": "random"})
    t = A.competence_rates(dev, rnd).set_index("pool")
    assert t.loc["developmental", "competent_fraction"] == 0.05
    assert t.loc["random", "competent_fraction"] == 0.006
    assert t.loc["developmental", "ratio_vs_random"] == pytest.approx(0.05 / 0.006)
    assert t.loc["developmental", "n_low_mid"] == 3 and t.loc["random", "n_high_mid"] == 6
    assert t.loc["random", "n_weak"] == 994


def acrobot_frame():
    grid = [(0.0, 0.0), (0.001, 0.05)]
    rows = []
    for net, (b_len, o_len) in {1: ([100, 500], [50, 100]), 2: ([300, 500], [500, 200])}.items():
        for (eta, decay), lens in zip(grid, (b_len, o_len), strict=True):
            r = -np.array(lens, float) + 1  # reward -(L - 1) per episode
            b = -np.array(b_len, float) + 1
            rows.append(
                {
                    "network_id": net,
                    "stratum": "high_mid",
                    "eta": eta,
                    "decay": decay,
                    "rewards": list(r),
                    "baseline_rewards": list(b),
                    "lengths": lens,
                    "baseline_lengths": b_len,
                    "variant": "link_mass",
                    "switch_step": 50,
                    "protocol": "always",
                }
            )
    return frame(rows)


def test_unsolved_fraction():
    f = acrobot_frame()
    c = A.unsolved_fraction(f, max_steps=500).set_index("t")
    assert len(c) == 501 and (c.n_episodes == 4).all()
    base = c["unsolved_baseline"]
    assert base[[0, 99, 100, 299, 300, 500]].tolist() == [1, 1, 0.75, 0.75, 0.5, 0.5]
    orc = c["unsolved_oracle"]  # oracle points: both networks' plastic rows
    assert orc[[49, 50, 100, 199, 200, 500]].tolist() == [1, 0.75, 0.5, 0.5, 0.25, 0.25]
    with pytest.raises(ValueError):
        A.unsolved_fraction(A.prepare(f))


# ----------------------------------------------------------------------------- figures


def assert_png(path):
    assert path.exists() and path.stat().st_size > 5000
    img = mpimg.imread(path)
    assert img.ndim == 3 and img.shape[0] > 100 and img.shape[1] > 100
    assert img[..., :3].std() > 0.05  # not a blank canvas


def test_figures(sweep, tmp_path):
    pts = A.point_gains(sweep)
    assert_png(F.heatmap_figure(pts, "high_mid", tmp_path / "h.png"))
    t = A.stratum_table(sweep, n_boot=50)
    assert_png(F.cohens_d_figure(t, tmp_path / "d.png"))
    assert_png(F.oracle_eta_figure(A.oracle_eta_distribution(sweep), tmp_path / "e.png"))
    _, prem = A.adaptation_premium(ns_frame({1: 30, 2: 40, 3: 20}), frame(base_rows()))
    _, prem2 = A.adaptation_premium(
        ns_frame({1: 10, 2: 45, 3: 20}, variant="gravity_2x"), frame(base_rows())
    )
    assert_png(F.adaptation_premium_figure(pd.concat([prem, prem2]), tmp_path / "p.png"))
    assert_png(
        F.unsolved_figure(A.unsolved_fraction(acrobot_frame()), tmp_path / "u.png", switch_step=50)
    )
    gains, _ = A.dose_response(ns_frame({1: 30, 2: 40, 3: 20}))
    assert_png(F.dose_response_figure(gains, tmp_path / "r.png"))
    assert F.stars(1e-4) == "***" and F.stars(0.2) == "ns" and F.stars(float("nan")) == ""


# ----------------------------------------------------------------------------- driver


def test_analyze_driver(sweep, tmp_path):
    static = frame(base_rows())
    ns = ns_frame({1: 30, 2: 40, 3: 20}, extra_point=False)
    off_on = ns_frame({1: 15, 2: 30, 3: 0}, protocol="off_on", extra_point=False)
    pool = pa.Table.from_pydict(
        {f.name: [None] * 10 for f in POOL_SCHEMA}, schema=POOL_SCHEMA
    ).to_pandas()
    pool["stratum"] = ["weak"] * 8 + ["perfect", "low_mid"]
    pool["source"] = ["random"] * 5 + ["morphonas"] * 5
    m = A.analyze(
        {"primary": sweep, "static": static, "ns": ns, "off_on": off_on, "dose": dose_frame()},
        tmp_path,
        pools={"all": pool},
        n_boot=20,
        roles={
            "static": "static",
            "nonstationary": "ns",
            "off_on": "off_on",
            "always": "ns",
            "unsolved": "ns",
        },
    )
    assert m["primary.high_mid.oracle_gain"] == pytest.approx(25.0)
    assert m["primary.high_mid.regret"] == pytest.approx(1 - (40 / 3) / 25)
    assert "primary.perfect.regret" not in m  # "---" (NaN) left out
    assert m["primary.perfect.cohens_d"] == 0.0
    assert m["premium.heavy_pole_s200.high_mid.premium_mean"] == pytest.approx(5.0)
    assert m["dw_ratio.ns.heavy_pole_s200.high_mid"] == pytest.approx(2.0)
    assert m["retention.heavy_pole_s200.high_mid.retention"] == pytest.approx(0.5)
    assert m["competence.developmental"] == pytest.approx(0.4)
    assert m["competence.random"] == pytest.approx(0.0)
    assert "competence.ratio" not in m  # 0.4 / 0: infinite, left out
    assert m["dose.dose.heavy_pole.high_mid.rho"] == pytest.approx(-1.0)  # auto-detected
    assert m["dose.dose.heavy_pole.perfect.rho"] == pytest.approx(1.0)
    assert m["dose.heavy_pole_s100.high_mid.oracle_gain"] == pytest.approx(2.0)
    assert all(math.isfinite(v) for v in m.values())
    strata = pd.read_csv(tmp_path / "tables" / "strata.csv")
    row = strata[(strata.sweep == "primary") & (strata.stratum == "high_mid")].iloc[0]
    assert row.oracle_gain == pytest.approx(25.0) and row.harm_rate == pytest.approx(4 / 12)
    for name in (
        "points",
        "oracle_eta",
        "network_oracle",
        "adaptation_premium",
        "weight_change",
        "off_on_retention",
        "unsolved",
        "competence",
        "dose_response",
        "dose_response_spearman",
        "transitions",
        "disruption",
        "phase2_helped",
    ):
        assert (tmp_path / "tables" / f"{name}.csv").stat().st_size > 50, name
    report = (tmp_path / "report.md").read_text()
    assert "+25.0" in report and "46.7%" in report  # oracle gain and regret of high_mid
    figs = sorted(p.name for p in (tmp_path / "figures").glob("*.png"))
    assert "heatmap_primary_high_mid.png" in figs and "adaptation_premium.png" in figs
    assert "unsolved_ns_heavy_pole_s200.png" in figs and "dose_response_dose.png" in figs
    assert "heatmap_dose_heavy_pole_s300_perfect.png" in figs  # one per condition
    for p in (tmp_path / "figures").glob("*.png"):
        assert_png(p)
    for ref in [line for line in report.splitlines() if line.startswith("![")]:
        assert (tmp_path / ref[ref.index("(") + 1 : -1]).exists()


def test_analyze_single_sweep_and_bad_roles(sweep, tmp_path):
    m = A.analyze({"only": sweep}, tmp_path, n_boot=10, figures=False)
    assert m["only.low_mid.oracle_gain"] == 7.0
    assert not any(k.startswith(("premium", "retention", "dose")) for k in m)
    assert not (tmp_path / "figures").exists()
    with pytest.raises(ValueError, match="unknown role"):
        A.analyze({"only": sweep}, tmp_path, roles={"statik": "only"})
    with pytest.raises(ValueError, match="unknown sweep"):
        A.analyze({"only": sweep}, tmp_path, roles={"static": "nope"})


# ----------------------------------------------------------------------------- loading


def test_load_sweep_matches_prepare(sweep, tmp_path):
    d = tmp_path / "sweep"
    d.mkdir()
    table = pa.Table.from_pandas(sweep, schema=SWEEP_SCHEMA, preserve_index=False)
    import pyarrow.parquet as pq

    pq.write_table(table.slice(0, 13), d / "part-00000.parquet")
    pq.write_table(table.slice(13), d / "part-00001.parquet")
    fast = A.load_sweep(d, batch_rows=4)
    slow = A.prepare(pd.read_parquet(d))
    assert len(fast) == len(slow) == 30
    for c in ("row", "network_id", "eta", "decay", "gain", "gain_odd", "gain_even"):
        assert fast[c].tolist() == slow[c].tolist(), c
    assert fast.stratum.astype(str).tolist() == slow.stratum.astype(str).tolist()
    assert A.stratum_table(fast, n_boot=20).equals(A.stratum_table(slow, n_boot=20))
    raw = A.load_sweep(d, raw=True)
    assert list(raw.columns) == list(A.SWEEP_COLUMNS) and len(raw) == 30


def test_ragged_and_null_cells():
    m = A._matrix(pd.Series([np.array([1.0, 2.0]), None, [3.0]], dtype=object))
    assert m.shape == (3, 2)
    assert np.array_equal(m, [[1, 2], [np.nan, np.nan], [3, np.nan]], equal_nan=True)
    arrow = A._matrix(pa.array([[1.0, 2.0], [3.0, None]]))
    assert np.array_equal(arrow, [[1, 2], [3, np.nan]], equal_nan=True)
    # a row without any episode is dropped; the rest is analysed
    rows = rows_for(1, "high_mid", 400.0, [[1] * 2, [2] * 2], grid=GRID[:2])
    rows[0]["rewards"] = None
    p = A.prepare(frame(rows))
    assert len(p) == 1 and p.gain.tolist() == [2.0]


def test_conditions_are_separate():
    rows = []
    for variant, g in (("heavy_pole", 10.0), ("gravity_2x", 30.0)):
        rows += rows_for(
            1, "high_mid", 400.0, [[g] * 2, [0] * 2], grid=GRID[1:3], variant=variant, switch=200
        )
        rows += rows_for(
            1,
            "high_mid",
            400.0,
            [[g] * 2, [0] * 2],
            grid=GRID[1:3],
            variant=variant,
            switch=200,
            protocol="off_on",
        )
    t = A.oracle_summary(frame(rows)).set_index("condition")["oracle_gain"].to_dict()
    assert t == {
        "gravity_2x_s200": 30.0,
        "gravity_2x_s200_off_on": 30.0,
        "heavy_pole_s200": 10.0,
        "heavy_pole_s200_off_on": 10.0,
    }
