"""Statistics across sweeps or pools: adaptation premium, weight-change ratio, OFF->ON
retention, dose-response, competence rates and the unsolved-fraction curves."""

from __future__ import annotations

import warnings

import numpy as np
import pandas as pd
from scipy import stats

from ...envs.tasks import STRATA
from .per_network import _networks, network_table
from .preparing import GROUP, _groups, _matrix, _stratum_order, prepare

# --------------------------------------------------------------------------- across sweeps


def _shared(a: pd.DataFrame, b: pd.DataFrame) -> tuple[pd.DataFrame, pd.DataFrame]:
    """``a`` and ``b`` restricted to the (network_id, eta, decay) points both contain."""
    keys = ["network_id", "eta", "decay"]
    common = a[keys].drop_duplicates().merge(b[keys].drop_duplicates(), on=keys)
    return a.merge(common, on=keys), b.merge(common, on=keys)


def _wilcoxon_p(x: np.ndarray) -> float:
    x = x[np.isfinite(x)]
    if not np.any(x != 0):
        return np.nan
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return float(stats.wilcoxon(x).pvalue)


def adaptation_premium(
    nonstationary: pd.DataFrame, static: pd.DataFrame
) -> tuple[pd.DataFrame, pd.DataFrame]:
    """Non-stationary oracle gain minus static oracle gain, per network and per stratum.

    ``nonstationary`` may hold several conditions (variants / switch steps); each is
    compared with the whole ``static`` frame over the (network, eta, decay) points both
    contain. Returns ``(per_network, per_stratum)``: per network ``condition``,
    ``variant``, ``switch_step``, ``network_id``, ``stratum``, ``ns_oracle_gain``,
    ``static_oracle_gain``, ``premium``; per (condition, stratum) ``n_networks``, the two
    mean oracle gains, ``premium`` (mean), ``premium_median``, ``frac_positive`` and
    ``wilcoxon_p`` (two-sided signed-rank; NaN when every premium is 0).
    """
    ns, st = prepare(nonstationary), prepare(static)
    nets = []
    for cond, g in ns.groupby("condition", observed=True, sort=True):
        mine = st[st["network_id"].isin(g["network_id"].unique())]
        a, b = _shared(g, mine.drop(columns="condition").assign(condition=cond))
        if a.empty:
            continue
        na, nb = network_table(a), network_table(b)
        m = na[
            ["condition", "variant", "switch_step", "network_id", "stratum", "oracle_gain"]
        ].merge(nb[["network_id", "oracle_gain"]], on="network_id", suffixes=("_ns", "_static"))
        nets.append(m)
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
        per_net = pd.DataFrame(columns=cols)
    else:
        per_net = pd.concat(nets, ignore_index=True).rename(
            columns={"oracle_gain_ns": "ns_oracle_gain", "oracle_gain_static": "static_oracle_gain"}
        )
        per_net["premium"] = per_net["ns_oracle_gain"] - per_net["static_oracle_gain"]
        per_net = per_net[cols]
    keys = ["condition", "variant", "switch_step", "stratum"]
    per_net = _stratum_order(per_net, ["condition", "stratum", "network_id"])
    t = (
        _groups(per_net.assign(pos=per_net["premium"] > 0), keys)
        .agg(
            n_networks=("network_id", "size"),
            ns_oracle_gain=("ns_oracle_gain", "mean"),
            static_oracle_gain=("static_oracle_gain", "mean"),
            premium=("premium", "mean"),
            premium_median=("premium", "median"),
            frac_positive=("pos", "mean"),
            wilcoxon_p=("premium", lambda s: _wilcoxon_p(s.to_numpy(np.float64))),
        )
        .reset_index()
    )
    return per_net, _stratum_order(t, ["condition", "stratum"])


def weight_change_ratio(frame: pd.DataFrame) -> pd.DataFrame:
    """Phase-2 / phase-1 weight change per (condition, stratum) over the plastic rows and
    the episodes that reached phase 2: ``n_episodes`` (such episodes), ``mean_dw_phase1``,
    ``mean_dw_phase2`` and ``dw_ratio`` = phase 2 / phase 1 (NaN without such episodes)."""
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


def off_on_retention(off_on: pd.DataFrame, always: pd.DataFrame) -> pd.DataFrame:
    """OFF->ON oracle gain as a share of the always-on oracle gain.

    Each (variant, switch step) of ``off_on`` is paired with the rows of ``always`` of the
    same variant and switch step, over the (network, eta, decay) points both contain.
    Per (variant, switch_step, stratum): ``n_networks``, ``off_on_gain`` / ``always_gain``
    (mean oracle gains), ``retention`` = off_on_gain / always_gain (NaN when always_gain
    <= 0), ``frac_improved_off_on`` and ``frac_improved_always`` (oracle gain > 0).
    """
    oo, al = prepare(off_on), prepare(always)
    parts = []
    keys = ["variant", "switch_step"]
    for (variant, switch), g in oo.groupby(keys, sort=True, dropna=False, observed=True):
        same = (al["variant"] == variant) & (
            (al["switch_step"] == switch) | (al["switch_step"].isna() & pd.isna(switch))
        )
        a, b = _shared(g.assign(condition="x"), al[same].assign(condition="x"))
        if a.empty:
            continue
        na, nb = network_table(a), network_table(b)
        m = na[["network_id", "stratum", "oracle_gain"]].merge(
            nb[["network_id", "oracle_gain"]], on="network_id", suffixes=("_oo", "_al")
        )
        parts.append(m.assign(variant=variant, switch_step=switch))
    cols = [
        "variant",
        "switch_step",
        "stratum",
        "n_networks",
        "off_on_gain",
        "always_gain",
        "retention",
        "frac_improved_off_on",
        "frac_improved_always",
    ]
    if not parts:
        return pd.DataFrame(columns=cols)
    m = pd.concat(parts, ignore_index=True)
    m = m.assign(imp_oo=m["oracle_gain_oo"] > 0, imp_al=m["oracle_gain_al"] > 0)
    t = (
        _groups(m, [*keys, "stratum"])
        .agg(
            n_networks=("network_id", "size"),
            off_on_gain=("oracle_gain_oo", "mean"),
            always_gain=("oracle_gain_al", "mean"),
            frac_improved_off_on=("imp_oo", "mean"),
            frac_improved_always=("imp_al", "mean"),
        )
        .reset_index()
    )
    t["retention"] = t["off_on_gain"] / t["always_gain"].where(t["always_gain"] > 0)
    return _stratum_order(t[cols], [*keys, "stratum"])


def dose_response(
    frame: pd.DataFrame, networks: pd.DataFrame | None = None
) -> tuple[pd.DataFrame, pd.DataFrame]:
    """Oracle gain against the switch step.

    Returns ``(gains, spearman)``: ``gains`` per (variant, protocol, stratum, switch_step)
    with ``n_networks``, ``oracle_gain`` (mean) and ``frac_improved``; ``spearman`` per
    (variant, protocol, stratum) with ``n_switch_steps``, ``rho`` / ``p`` (mean gains
    against switch steps) and ``rho_networks`` / ``p_networks`` (every network's oracle
    gain against its switch step). Rows without a switch step are ignored; rho is NaN
    with fewer than two switch steps or constant gains.
    """
    n = _networks(frame, networks)
    n = n[n["switch_step"].notna()]
    keys = ["variant", "protocol", "stratum"]
    gains = (
        _groups(n.assign(imp=n["oracle_gain"] > 0), [*keys, "switch_step"])
        .agg(
            n_networks=("network_id", "size"),
            oracle_gain=("oracle_gain", "mean"),
            frac_improved=("imp", "mean"),
        )
        .reset_index()
    )
    gains = _stratum_order(gains, [*keys, "switch_step"])

    def rho(x, y):
        if len(np.unique(x)) < 2 or np.ptp(y) == 0:
            return np.nan, np.nan
        r = stats.spearmanr(x, y)
        return float(r.statistic), float(r.pvalue)

    rows = []
    for key, g in _groups(gains, keys):
        nets = n[(n["variant"] == key[0]) & (n["protocol"] == key[1]) & (n["stratum"] == key[2])]
        r, pv = rho(g["switch_step"].to_numpy(), g["oracle_gain"].to_numpy())
        rn, pn = rho(nets["switch_step"].to_numpy(), nets["oracle_gain"].to_numpy())
        rows.append(
            {
                **dict(zip(keys, key, strict=True)),
                "n_switch_steps": len(g),
                "rho": r,
                "p": pv,
                "rho_networks": rn,
                "p_networks": pn,
            }
        )
    cols = [*keys, "n_switch_steps", "rho", "p", "rho_networks", "p_networks"]
    return gains, _stratum_order(pd.DataFrame(rows, columns=cols), keys)


def competence_rates(developmental: pd.DataFrame, random: pd.DataFrame) -> pd.DataFrame:
    """Competence (not weak) of a developmental and a random-graph pool (POOL_SCHEMA
    frames). One row per pool: ``n``, ``n_competent``, ``competent_fraction``,
    ``ratio_vs_random`` (this pool's fraction / the random pool's; inf when the random
    pool has none and this one has some) and ``n_<stratum>`` counts."""
    rows = []
    for name, pool in (("developmental", developmental), ("random", random)):
        s = pool["stratum"].astype(object)
        counts = s.value_counts()
        n = len(s)
        comp = int((s.notna() & (s != "weak")).sum())
        rows.append(
            {
                "pool": name,
                "n": n,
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
