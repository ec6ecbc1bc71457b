"""Statistics across sweeps or pools, as the published numbers were computed
(STATISTICS.md 10-13): adaptation premium, OFF->ON retention (and its always-on oracle),
dose-response, competence rates; plus the project's weight-change ratio and the
unsolved-fraction curves."""

from __future__ import annotations

import warnings

import numpy as np
import pandas as pd
from scipy import stats

from ...envs.tasks import STRATA
from .per_network import network_table
from .preparing import GROUP, _groups, _matrix, _stratum_order, prepare

# --------------------------------------------------------------------------- across sweeps


def _wilcoxon_p(x: np.ndarray) -> float:
    """scipy ``wilcoxon(x)`` with its defaults (two-sided, zero differences dropped, no
    continuity correction); NaN when every difference is 0."""
    x = x[np.isfinite(x)]
    if not np.any(x != 0):
        return np.nan
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return float(stats.wilcoxon(x).pvalue)


def _max_per_network(p: pd.DataFrame, value: str, keys=("condition", "network_id")) -> pd.DataFrame:
    keys = list(keys)
    m = p.groupby(keys, observed=True, sort=True).agg(
        value=(value, "max"), stratum=("stratum", "first")
    )
    return m.reset_index().rename(columns={"value": value})


PREMIUM_COLUMNS = [
    "condition",
    "variant",
    "switch_step",
    "stratum",
    "n_matched",
    "static_oracle_mean",
    "nonstat_oracle_mean",
    "premium_mean",
    "premium_median",
    "premium_std",
    "frac_premium_positive",
    "ttest_t",
    "ttest_p",
    "wilcoxon_p",
]


def adaptation_premium(
    nonstationary: pd.DataFrame, static: pd.DataFrame, min_wilcoxon: int = 10
) -> tuple[pd.DataFrame, pd.DataFrame]:
    """Adaptation premium, STATISTICS.md 10: per network P(n) = max of the whole-episode
    gain over EVERY row of the non-stationary condition (eta = 0 included) minus max of the
    gain over EVERY row of the static sweep (its full grid, eta = 0 included), networks
    matched by network_id, grouped by the non-stationary sweep's stratum.

    ``nonstationary`` may hold several conditions (variants / switch steps); each is
    compared with the whole ``static`` frame. Returns ``(per_network, per_stratum)``: per
    network ``condition``, ``variant``, ``switch_step``, ``network_id``, ``stratum``,
    ``ns_oracle_gain``, ``static_oracle_gain``, ``premium``; per (condition, stratum) the
    published fields ``n_matched``, ``static_oracle_mean``, ``nonstat_oracle_mean``,
    ``premium_mean``, ``premium_median``, ``premium_std`` (POPULATION SD, ddof 0),
    ``frac_premium_positive``, ``ttest_t`` / ``ttest_p`` (paired t-test) and
    ``wilcoxon_p`` (scipy defaults; only with at least ``min_wilcoxon`` networks, else
    NaN).
    """
    ns, st = prepare(nonstationary), prepare(static)
    st_o = st.groupby("network_id", sort=True)["gain"].max().rename("static_oracle_gain")
    nets = []
    for cond, g in ns.groupby("condition", observed=True, sort=True):
        o = _max_per_network(g, "gain").rename(columns={"gain": "ns_oracle_gain"})
        first = g.groupby("network_id", sort=True)[["variant", "switch_step"]].first()
        o = o.merge(first.reset_index(), on="network_id").merge(st_o.reset_index(), on="network_id")
        if not o.empty:
            nets.append(o.assign(condition=cond))
    cols = [
        "condition",
        "variant",
        "switch_step",
        "network_id",
        "stratum",
        "ns_oracle_gain",
        "static_oracle_gain",
        "premium",
    ]
    if not nets:
        return pd.DataFrame(columns=cols), pd.DataFrame(columns=PREMIUM_COLUMNS)
    per_net = pd.concat(nets, ignore_index=True)
    per_net["premium"] = per_net["ns_oracle_gain"] - per_net["static_oracle_gain"]
    per_net = _stratum_order(per_net[cols], ["condition", "stratum", "network_id"])
    rows = []
    keys = ["condition", "variant", "switch_step", "stratum"]
    for key, g in _groups(per_net, keys):
        prem = g["premium"].to_numpy(np.float64)
        a, b = (
            g["ns_oracle_gain"].to_numpy(np.float64),
            g["static_oracle_gain"].to_numpy(np.float64),
        )
        t = tp = np.nan
        if len(g) >= 2 and np.ptp(prem) > 0:
            res = stats.ttest_rel(a, b)
            t, tp = float(res.statistic), float(res.pvalue)
        rows.append(
            {
                **dict(zip(keys, key, strict=True)),
                "n_matched": len(g),
                "static_oracle_mean": b.mean(),
                "nonstat_oracle_mean": a.mean(),
                "premium_mean": prem.mean(),
                "premium_median": float(np.median(prem)),
                "premium_std": float(np.std(prem)),
                "frac_premium_positive": float((prem > 0).mean()),
                "ttest_t": t,
                "ttest_p": tp,
                "wilcoxon_p": _wilcoxon_p(prem) if len(g) >= min_wilcoxon else np.nan,
            }
        )
    t = pd.DataFrame(rows, columns=PREMIUM_COLUMNS)
    return per_net, _stratum_order(t, ["condition", "stratum"])


def weight_change_ratio(frame: pd.DataFrame) -> pd.DataFrame:
    """Phase-2 / phase-1 weight change per (condition, stratum) over the plastic rows and
    the episodes that reached phase 2 (a project statistic; the paper's |dw| ratios are not
    reproducible, STATISTICS.md 15): ``n_episodes`` (such episodes), ``mean_dw_phase1``,
    ``mean_dw_phase2`` and ``dw_ratio`` = phase 2 / phase 1 (NaN without such episodes,
    e.g. on an imported sweep, which has no per-episode lists)."""
    p = prepare(frame)
    d = p[p["eta"] != 0]
    t = (
        _groups(d)
        .agg(n_episodes=("n_phase2", "sum"), s1=("dw1_sum", "sum"), s2=("dw2_sum", "sum"))
        .reset_index()
    )
    cnt = t["n_episodes"].where(t["n_episodes"] > 0)
    t["mean_dw_phase1"] = t.pop("s1") / cnt
    t["mean_dw_phase2"] = t.pop("s2") / cnt
    t["dw_ratio"] = t["mean_dw_phase2"] / t["mean_dw_phase1"].where(t["mean_dw_phase1"] > 0)
    return _stratum_order(t)


RETENTION_COLUMNS = [
    "variant",
    "switch_step",
    "stratum",
    "n_networks",
    "off_on_oracle",
    "always_oracle",
    "retention",
    "frac_off_on_positive",
    "frac_always_positive",
]


def off_on_retention(off_on: pd.DataFrame, always: pd.DataFrame) -> pd.DataFrame:
    """OFF->ON retention, STATISTICS.md 11, per (variant, switch step, stratum), each
    OFF->ON (variant, switch step) paired with the always-on rows of the same variant and
    switch step, networks matched by network_id:

    * AO(n) = max phase-2 gain over the always-on rows except (eta, lambda) = (0, 0) (the
      inert (0, 0.01) row stays, so AO >= 0 on the published grid);
    * OO(n) = max phase-2 gain over the OFF->ON rows with eta != 0 (may be < 0);
    * ``retention`` = mean OO / mean AO (NaN when mean AO <= 0); ``off_on_oracle`` /
      ``always_oracle`` the two means, ``frac_off_on_positive`` (OO > 0) and
      ``frac_always_positive`` (AO > 0).
    """
    oo, al = prepare(off_on), prepare(always)
    oo = oo[oo["eta"] != 0]
    al = al[~((al["eta"] == 0) & (al["decay"] == 0))]
    parts = []
    keys = ["variant", "switch_step"]
    for (variant, switch), g in oo.groupby(keys, sort=True, dropna=False, observed=True):
        same = (al["variant"] == variant) & (
            (al["switch_step"] == switch) | (al["switch_step"].isna() & pd.isna(switch))
        )
        a = _max_per_network(g, "gain_phase2", ["network_id"])
        b = _max_per_network(al[same], "gain_phase2", ["network_id"])
        m = a.merge(b.drop(columns="stratum"), on="network_id", suffixes=("_oo", "_al"))
        if not m.empty:
            parts.append(m.assign(variant=variant, switch_step=switch))
    if not parts:
        return pd.DataFrame(columns=RETENTION_COLUMNS)
    m = pd.concat(parts, ignore_index=True)
    m = m.assign(pos_oo=m["gain_phase2_oo"] > 0, pos_al=m["gain_phase2_al"] > 0)
    t = (
        _groups(m, [*keys, "stratum"])
        .agg(
            n_networks=("network_id", "size"),
            off_on_oracle=("gain_phase2_oo", "mean"),
            always_oracle=("gain_phase2_al", "mean"),
            frac_off_on_positive=("pos_oo", "mean"),
            frac_always_positive=("pos_al", "mean"),
        )
        .reset_index()
    )
    t["retention"] = t["off_on_oracle"] / t["always_oracle"].where(t["always_oracle"] > 0)
    return _stratum_order(t[RETENTION_COLUMNS], [*keys, "stratum"])


def always_on_oracle(frame: pd.DataFrame) -> pd.DataFrame:
    """The always-on oracle of OFF->ON retention alone (its denominator), per (condition,
    stratum) of a non-stationary sweep: ``n_networks`` and ``always_oracle`` = mean over
    networks of the max phase-2 gain over every row except (eta, lambda) = (0, 0)
    (published heavy pole: 50.383 / 77.792 / 32.742 / 8.202)."""
    p = prepare(frame)
    p = p[p["switch_step"].notna() & (p["protocol"] != "off_on")]
    p = p[~((p["eta"] == 0) & (p["decay"] == 0))]
    m = _max_per_network(p, "gain_phase2")
    t = (
        _groups(m)
        .agg(n_networks=("network_id", "size"), always_oracle=("gain_phase2", "mean"))
        .reset_index()
    )
    return _stratum_order(t)


def exact_spearman_p(x: np.ndarray, y: np.ndarray) -> float:
    """One-sided exact permutation p of Spearman's rho (the share of the n! orderings of
    ``y`` with a rho at least as extreme in the observed direction); for n <= 8. n = 4 and
    rho = 1 give 1/24 = 0.042 (STATISTICS.md 12)."""
    from itertools import permutations

    x, y = np.asarray(x, float), np.asarray(y, float)
    if len(x) < 2 or len(x) > 8 or np.ptp(x) == 0 or np.ptp(y) == 0:
        return np.nan
    rx, ry = stats.rankdata(x), stats.rankdata(y)
    obs = float(np.corrcoef(rx, ry)[0, 1])
    rhos = np.array([np.corrcoef(rx, ry[list(q)])[0, 1] for q in permutations(range(len(y)))])
    tol = 1e-12
    hit = rhos >= obs - tol if obs >= 0 else rhos <= obs + tol
    return float(hit.mean())


def dose_response(
    frame: pd.DataFrame, networks: pd.DataFrame | None = None, max_steps: int = 500
) -> tuple[pd.DataFrame, pd.DataFrame]:
    """Dose-response, STATISTICS.md 12: over the rows with eta != 0, per (variant,
    protocol, stratum, switch step t) the mean over networks of each network's max
    phase-2 gain (``oracle_gain``; ``n_networks``, ``frac_improved`` = max > 0) and the
    post-switch duration ``duration`` = max_steps - t. Per (variant, protocol, stratum):
    ``rho`` = Spearman rho between the durations and those means (the paper's rho = +1.0)
    with ``p_exact``, the one-sided exact permutation p (n = 4 switch steps: scipy's
    t-approximation is degenerate, and the paper gives no p); for reference ``rho_networks``
    / ``p_networks``: every network's max phase-2 gain against its duration (scipy).
    Rows without a switch step are ignored; rho is NaN with fewer than two switch steps or
    constant means. (``networks`` is accepted for compatibility and not used.)"""
    del networks
    p = prepare(frame)
    p = p[p["switch_step"].notna() & (p["eta"] != 0)]
    keys = ["variant", "protocol", "stratum"]
    per_net = _max_per_network(p, "gain_phase2", ["condition", "network_id"])
    first = p.groupby(["condition", "network_id"], observed=True)[
        ["variant", "protocol", "switch_step"]
    ].first()
    per_net = per_net.merge(first.reset_index(), on=["condition", "network_id"])
    per_net["duration"] = max_steps - per_net["switch_step"]
    gains = (
        _groups(per_net.assign(imp=per_net["gain_phase2"] > 0), [*keys, "switch_step"])
        .agg(
            n_networks=("network_id", "size"),
            duration=("duration", "first"),
            oracle_gain=("gain_phase2", "mean"),
            frac_improved=("imp", "mean"),
        )
        .reset_index()
    )
    gains = _stratum_order(gains, [*keys, "switch_step"])

    def rho(x, y):
        if len(np.unique(x)) < 2 or np.ptp(y) == 0:
            return np.nan, np.nan
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            r = stats.spearmanr(x, y)
        return float(r.statistic), float(r.pvalue)

    rows = []
    for key, g in _groups(gains, keys):
        sel = (
            (per_net["variant"] == key[0])
            & (per_net["protocol"] == key[1])
            & (per_net["stratum"] == key[2])
        )
        nets = per_net[sel]
        x, y = g["duration"].to_numpy(np.float64), g["oracle_gain"].to_numpy(np.float64)
        r, _ = rho(x, y)
        rn, pn = rho(
            nets["duration"].to_numpy(np.float64), nets["gain_phase2"].to_numpy(np.float64)
        )
        rows.append(
            {
                **dict(zip(keys, key, strict=True)),
                "n_switch_steps": len(g),
                "rho": r,
                "p_exact": exact_spearman_p(x, y) if np.isfinite(r) else np.nan,
                "rho_networks": rn,
                "p_networks": pn,
            }
        )
    cols = [*keys, "n_switch_steps", "rho", "p_exact", "rho_networks", "p_networks"]
    return gains, _stratum_order(pd.DataFrame(rows, columns=cols), keys)


def competence_rates(developmental: pd.DataFrame, random: pd.DataFrame) -> pd.DataFrame:
    """Competence (baseline stratum not weak) of a developmental and a random-graph pool
    (POOL_SCHEMA frames), STATISTICS.md 13. One row per pool: ``n`` (the denominator: the
    VALID networks), ``n_invalid``, ``n_competent``, ``competent_fraction``,
    ``ratio_vs_random`` (this pool's fraction / the random pool's; inf when the random
    pool has none and this one has some) and ``n_<stratum>`` counts.

    Valid = a row with a stratum and, when the frame has a ``valid`` column, ``valid``
    True: the published random-RNN denominator is the 11,586 valid of 11,810 generated
    graphs, the MorphoNAS one the 50,000 valid networks of the pool (a morphoplast pool
    holds valid networks only; its control graphs are resampled until valid)."""
    rows = []
    for name, pool in (("developmental", developmental), ("random", random)):
        s = pool["stratum"].astype(object)
        valid = s.notna().to_numpy().copy()
        if "valid" in pool.columns:
            valid &= pool["valid"].fillna(False).astype(bool).to_numpy()
        s = s[valid]
        counts = s.value_counts()
        comp = int((s != "weak").sum())
        n = len(s)
        rows.append(
            {
                "pool": name,
                "n": n,
                "n_invalid": int((~valid).sum()),
                "n_competent": comp,
                "competent_fraction": comp / n if n else np.nan,
                **{f"n_{k}": int(counts.get(k, 0)) for k in STRATA},
            }
        )
    t = pd.DataFrame(rows)
    rnd = t["competent_fraction"].iloc[1]
    with np.errstate(invalid="ignore", divide="ignore"):
        t["ratio_vs_random"] = np.divide(t["competent_fraction"].to_numpy(), rnd)
    return t[
        [
            "pool",
            "n",
            "n_invalid",
            "n_competent",
            "competent_fraction",
            "ratio_vs_random",
            *[f"n_{k}" for k in STRATA],
        ]
    ]


def unsolved_fraction(
    sweep: pd.DataFrame,
    max_steps: int = 500,
    prepared: pd.DataFrame | None = None,
    networks: pd.DataFrame | None = None,
) -> pd.DataFrame:
    """Fraction of episodes not yet solved at each step t = 0..max_steps, per
    (condition, stratum), for the baseline episodes and the oracle points' episodes.

    ``sweep`` must be the raw frame (``lengths`` and ``baseline_lengths`` lists);
    ``prepared`` / ``networks`` must come from it when given. Columns: ``condition``,
    ``stratum``, ``t``, ``unsolved_baseline``, ``unsolved_oracle``, ``n_episodes``,
    ``n_networks``.
    """
    if "lengths" not in sweep.columns or "baseline_lengths" not in sweep.columns:
        raise ValueError("unsolved_fraction needs the raw sweep's lengths and baseline_lengths")
    n = (
        network_table(prepare(sweep) if prepared is None else prepared)
        if networks is None
        else networks
    )
    t = np.arange(max_steps + 1)

    def curve(lengths: np.ndarray) -> tuple[np.ndarray, int]:
        L = lengths[np.isfinite(lengths)]
        solved = L[L < max_steps].astype(np.int64)
        solved = solved[solved >= 0]
        by_t = np.cumsum(np.bincount(solved, minlength=max_steps + 1)[: max_steps + 1])
        return (1.0 - by_t / len(L) if len(L) else np.full(t.size, np.nan)), len(L)

    parts = []
    for key, g in _groups(n):
        rows = g["oracle_row"].to_numpy()
        u_or, n_ep = curve(_matrix(sweep["lengths"].iloc[rows]).ravel())
        u_b, _ = curve(_matrix(sweep["baseline_lengths"].iloc[rows]).ravel())
        parts.append(
            pd.DataFrame(
                {
                    "condition": key[0],
                    "stratum": key[1],
                    "t": t,
                    "unsolved_baseline": u_b,
                    "unsolved_oracle": u_or,
                    "n_episodes": n_ep,
                    "n_networks": len(g),
                }
            )
        )
    cols = [
        "condition",
        "stratum",
        "t",
        "unsolved_baseline",
        "unsolved_oracle",
        "n_episodes",
        "n_networks",
    ]
    if not parts:
        return pd.DataFrame(columns=cols)
    return _stratum_order(pd.concat(parts, ignore_index=True), [*GROUP, "t"])
