"""Statistics of a non-stationary sweep (a condition with a switch step), as the authors'
B0.6 analysis computed them (STATISTICS.md 10; the fields of ``B0_6_analysis.json``, rules
in ``/work/shared/golden/analysis/README.md``). Phase 1 = steps 1 .. switch - 1 (at most
switch - 1 reward on CartPole), phase 2 = from the switch step on (at most max_steps -
switch + 1). Every table is per (condition, stratum) and only holds conditions with a
switch step. ``decay`` (the published 0.01) selects the rows of the tables that the
authors restricted to one lambda; a condition without that lambda gets no row there."""

from __future__ import annotations

import warnings

import numpy as np
import pandas as pd
from scipy import stats

from .preparing import GROUP, _first_max, _groups, _stratum_order, prepare

NS_DECAY = 0.01  # the lambda of the published per-network / activity / phase-1 tables
ACTIVE_DW = 1e-10  # a row "is plastic" when its phase's mean |dw| exceeds this


def _switched(frame: pd.DataFrame) -> pd.DataFrame:
    p = prepare(frame)
    return p[p["switch_step"].notna()]


def _at_decay(p: pd.DataFrame, decay: float) -> pd.DataFrame:
    return p[np.isclose(p["decay"].to_numpy(np.float64), decay, rtol=0, atol=1e-12)]


def disruption(frame: pd.DataFrame, max_steps: int = 500) -> pd.DataFrame:
    """How the switch disrupts the frozen networks, over the eta = 0 rows (both lambdas:
    the duplicate rows change no statistic): ``switch_step``, ``n_networks``, ``phase1_mean`` /
    ``phase2_mean`` (mean baseline phase rewards), ``phase1_share`` = phase1_mean / (switch
    - 1), ``phase2_share`` = phase2_mean / (max_steps - switch + 1), ``survival_rate``
    (share of rows with baseline phase-2 reward > 0) and ``phase2_std`` (POPULATION SD,
    ddof 0, as published)."""
    p = _switched(frame)
    d = p[p["eta"] == 0]
    t = (
        _groups(d.assign(survived=d["baseline_phase2"] > 0))
        .agg(
            n_networks=("network_id", "nunique"),
            switch_step=("switch_step", "first"),
            phase1_mean=("baseline_phase1", "mean"),
            phase2_mean=("baseline_phase2", "mean"),
            survival_rate=("survived", "mean"),
            phase2_std=("baseline_phase2", lambda s: float(np.std(s.to_numpy(np.float64)))),
        )
        .reset_index()
    )
    t["phase1_share"] = t["phase1_mean"] / (t["switch_step"] - 1)
    t["phase2_share"] = t["phase2_mean"] / (max_steps - t["switch_step"] + 1)
    cols = [*GROUP, "switch_step", "n_networks", "phase1_mean", "phase2_mean"]
    cols += ["phase1_share", "phase2_share"]
    return _stratum_order(t[[*cols, "survival_rate", "phase2_std"]])


def best_eta(frame: pd.DataFrame) -> pd.DataFrame:
    """Per (condition, stratum, decay): the cell means over networks of the phase-2 gain,
    the whole-episode gain and the phase-2 mean |dw| at each eta (eta = 0 included), and
    the eta with the highest mean phase-2 gain (ties: ascending eta): ``best_eta``,
    ``gain_phase2``, ``gain_total``, ``dw_phase2``, ``n_per_eta``."""
    p = _switched(frame)
    cells = (
        _groups(p, [*GROUP, "decay", "eta"])
        .agg(
            gain_phase2=("gain_phase2", "mean"),
            gain_total=("gain", "mean"),
            dw_phase2=("dw_phase2", "mean"),
            n_per_eta=("gain_phase2", "size"),
        )
        .reset_index()
    )
    cells = _stratum_order(cells, [*GROUP, "decay", "eta"])
    best = _first_max(cells, [*GROUP, "decay"], "gain_phase2").rename(columns={"eta": "best_eta"})
    cols = [*GROUP, "decay", "best_eta", "gain_phase2", "gain_total", "dw_phase2", "n_per_eta"]
    return _stratum_order(best[cols], [*GROUP, "decay"])


def plasticity_activity(frame: pd.DataFrame, decay: float = NS_DECAY) -> pd.DataFrame:
    """Is plasticity active? Over the rows with eta != 0 and lambda = ``decay``: ``n``
    (rows), ``dw_phase1_mean`` / ``dw_phase2_mean`` (means of the rows' phase mean |dw|)
    and ``phase1_active`` / ``phase2_active`` (share of rows with |dw| > 1e-10)."""
    p = _at_decay(_switched(frame), decay)
    d = p[p["eta"] != 0]
    d = d.assign(a1=d["dw_phase1"] > ACTIVE_DW, a2=d["dw_phase2"] > ACTIVE_DW)
    t = (
        _groups(d)
        .agg(
            n=("gain", "size"),
            dw_phase1_mean=("dw_phase1", "mean"),
            dw_phase2_mean=("dw_phase2", "mean"),
            phase1_active=("a1", "mean"),
            phase2_active=("a2", "mean"),
        )
        .reset_index()
    )
    return _stratum_order(t)


def phase2_networks(frame: pd.DataFrame, decay: float = NS_DECAY) -> pd.DataFrame:
    """Per network: the first row in file order with the largest phase-2 gain among its
    rows with eta != 0 and lambda = ``decay`` (``eta``, ``gain_phase2``, ``dw_phase2``,
    ``baseline_phase2``)."""
    p = _at_decay(_switched(frame), decay)
    best = _first_max(p[p["eta"] != 0], ["condition", "network_id"], "gain_phase2")
    cols = [*GROUP, "network_id", "eta", "decay", "gain_phase2", "dw_phase2", "baseline_phase2"]
    return _stratum_order(best[cols], [*GROUP, "network_id"])


def phase2_helped(
    frame: pd.DataFrame, decay: float = NS_DECAY, networks: pd.DataFrame | None = None
) -> pd.DataFrame:
    """Phase-2 "% helped" per (condition, stratum), from :func:`phase2_networks`: ``n``,
    ``helped`` (max phase-2 gain > 0), ``frac_helped``, ``mean_delta``, ``median_delta``
    (of those per-network maxima)."""
    n = phase2_networks(frame, decay) if networks is None else networks
    t = (
        _groups(n.assign(helped=n["gain_phase2"] > 0))
        .agg(
            n=("network_id", "size"),
            helped=("helped", "sum"),
            frac_helped=("helped", "mean"),
            mean_delta=("gain_phase2", "mean"),
            median_delta=("gain_phase2", "median"),
        )
        .reset_index()
    )
    return _stratum_order(t)


def dw_vs_improvement(
    frame: pd.DataFrame, decay: float = NS_DECAY, networks: pd.DataFrame | None = None
) -> pd.DataFrame:
    """Spearman rho and p (scipy) between the phase-2 mean |dw| and the phase-2 gain over
    the per-network rows of :func:`phase2_networks`, per (condition, stratum) with at least
    5 networks (as published): ``n``, ``spearman_rho``, ``p_value``."""
    n = phase2_networks(frame, decay) if networks is None else networks
    rows = []
    for key, g in _groups(n):
        rho = pv = np.nan
        x, y = g["dw_phase2"].to_numpy(np.float64), g["gain_phase2"].to_numpy(np.float64)
        if len(g) >= 5 and np.ptp(x) > 0 and np.ptp(y) > 0:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                r = stats.spearmanr(x, y)
            rho, pv = float(r.statistic), float(r.pvalue)
        rows.append(
            {**dict(zip(GROUP, key, strict=True)), "n": len(g), "spearman_rho": rho, "p_value": pv}
        )
    return _stratum_order(pd.DataFrame(rows, columns=[*GROUP, "n", "spearman_rho", "p_value"]))


def phase1_cost(frame: pd.DataFrame, decay: float = NS_DECAY) -> pd.DataFrame:
    """The phase-1 cost of plasticity: over the rows with lambda = ``decay`` (eta = 0
    included), per eta the mean phase-1 and phase-2 gains; the eta maximising their sum
    (ties: ascending eta): ``best_eta``, ``phase1_cost``, ``phase2_gain``, ``net_total``
    (their sum), ``n_per_eta``."""
    p = _at_decay(_switched(frame), decay)
    cells = (
        _groups(p, [*GROUP, "eta"])
        .agg(
            phase1_cost=("gain_phase1", "mean"),
            phase2_gain=("gain_phase2", "mean"),
            n_per_eta=("gain_phase1", "size"),
        )
        .reset_index()
    )
    cells = _stratum_order(cells, [*GROUP, "eta"])
    cells["net_total"] = cells["phase1_cost"] + cells["phase2_gain"]
    best = _first_max(cells, GROUP, "net_total").rename(columns={"eta": "best_eta"})
    cols = [*GROUP, "best_eta", "phase1_cost", "phase2_gain", "net_total", "n_per_eta"]
    return _stratum_order(best[cols])


def overall_helped(helped: pd.DataFrame) -> pd.DataFrame:
    """Per condition: ``helped`` / ``n`` summed over strata (the published overall_*)."""
    t = helped.groupby("condition", observed=True)[["helped", "n"]].sum().reset_index()
    t["frac_helped"] = t["helped"] / t["n"].where(t["n"] > 0)
    return t
