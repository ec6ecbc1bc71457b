"""Per-sweep statistics, one row per (condition, stratum): oracle, best fixed point and
regret, split-half cross-validation, harm, Cohen's d, Kruskal-Wallis, capture and
stratum transitions, all joined by :func:`stratum_table`."""

from __future__ import annotations

import warnings
from typing import Any

import numpy as np
import pandas as pd
from scipy import stats

from .per_network import _networks, network_table
from .preparing import GROUP, _first_max, _groups, _stratum_order, prepare

# --------------------------------------------------------------------------- per stratum


def point_gains(frame: pd.DataFrame) -> pd.DataFrame:
    """Per (condition, stratum, eta, decay): ``n_networks``, ``mean_gain``, ``sd_gain``,
    ``mean_gain_odd``, ``mean_gain_even``, ``frac_harmed`` (gain < 0), ``frac_improved``
    (gain > 0) and ``plastic`` (eta != 0). The heatmap's cells and the fixed-point
    candidates."""
    p = prepare(frame)
    d = p.assign(harmed=p["gain"] < 0, improved=p["gain"] > 0)
    t = (
        _groups(d, [*GROUP, "eta", "decay"])
        .agg(
            n_networks=("gain", "size"),
            mean_gain=("gain", "mean"),
            sd_gain=("gain", "std"),
            mean_gain_odd=("gain_odd", "mean"),
            mean_gain_even=("gain_even", "mean"),
            frac_harmed=("harmed", "mean"),
            frac_improved=("improved", "mean"),
        )
        .reset_index()
    )
    t["plastic"] = t["eta"] != 0
    return _stratum_order(t, [*GROUP, "eta", "decay"])


def oracle_summary(frame: pd.DataFrame, networks: pd.DataFrame | None = None) -> pd.DataFrame:
    """Per (condition, stratum): ``n_networks``, ``baseline_mean``, ``oracle_gain`` (mean
    oracle gain), ``oracle_gain_sd``, ``frac_improved`` (oracle gain > 0), and the oracle
    eta sign fractions ``frac_oracle_eta_neg`` / ``_zero`` / ``_pos`` over all networks and
    ``frac_oracle_eta_neg_improved`` / ``_pos_improved`` over the improved networks."""
    n = _networks(frame, networks)
    d = n.assign(
        improved=n["oracle_gain"] > 0,
        neg=n["oracle_eta"] < 0,
        zero=n["oracle_eta"] == 0,
        pos=n["oracle_eta"] > 0,
    )
    d = d.assign(
        neg_i=d["neg"].astype(np.float64).where(d["improved"]),
        pos_i=d["pos"].astype(np.float64).where(d["improved"]),
    )
    t = (
        _groups(d)
        .agg(
            n_networks=("network_id", "size"),
            baseline_mean=("baseline", "mean"),
            oracle_gain=("oracle_gain", "mean"),
            oracle_gain_sd=("oracle_gain", "std"),
            frac_improved=("improved", "mean"),
            frac_oracle_eta_neg=("neg", "mean"),
            frac_oracle_eta_zero=("zero", "mean"),
            frac_oracle_eta_pos=("pos", "mean"),
            n_improved=("improved", "sum"),
            frac_oracle_eta_neg_improved=("neg_i", "mean"),
            frac_oracle_eta_pos_improved=("pos_i", "mean"),
        )
        .reset_index()
    )
    return _stratum_order(t)


def oracle_eta_distribution(
    frame: pd.DataFrame, networks: pd.DataFrame | None = None
) -> pd.DataFrame:
    """Per (condition, stratum, eta level): ``n_networks`` whose oracle point has that
    eta, ``fraction`` of the stratum's networks, and ``n_improved`` / ``fraction_improved``
    (the same over networks with oracle gain > 0)."""
    n = _networks(frame, networks)
    n = n.assign(improved=n["oracle_gain"] > 0)
    t = (
        _groups(n, [*GROUP, "oracle_eta"])
        .agg(n_networks=("network_id", "size"), n_improved=("improved", "sum"))
        .reset_index()
    )
    t = t.rename(columns={"oracle_eta": "eta"})
    tot = _groups(t).transform("sum")
    t["fraction"] = t["n_networks"] / tot["n_networks"]
    with np.errstate(invalid="ignore", divide="ignore"):
        t["fraction_improved"] = t["n_improved"] / tot["n_improved"].where(tot["n_improved"] > 0)
    return _stratum_order(t, [*GROUP, "eta"])


def regret(fixed_gain: Any, oracle_gain: Any) -> Any:
    """``1 - fixed / oracle``; 1 where the oracle gain is <= 0; NaN where either is NaN."""
    f = np.asarray(fixed_gain, dtype=np.float64)
    o = np.asarray(oracle_gain, dtype=np.float64)
    with np.errstate(invalid="ignore", divide="ignore"):
        r = np.where(o > 0, 1.0 - f / np.where(o > 0, o, 1.0), 1.0)
    r = np.where(np.isnan(o) | np.isnan(f), np.nan, r)
    return r if r.ndim else float(r)


def best_fixed(
    frame: pd.DataFrame, networks: pd.DataFrame | None = None, points: pd.DataFrame | None = None
) -> pd.DataFrame:
    """Per (condition, stratum): the best fixed point ``best_fixed_eta`` /
    ``best_fixed_decay`` / ``best_fixed_plastic``, its mean gain ``best_fixed_gain``, the
    mean ``oracle_gain`` and the ``regret``."""
    pts = point_gains(frame) if points is None else points
    best = _first_max(pts, GROUP, "mean_gain")[[*GROUP, "eta", "decay", "plastic", "mean_gain"]]
    best = best.rename(
        columns={
            "eta": "best_fixed_eta",
            "decay": "best_fixed_decay",
            "plastic": "best_fixed_plastic",
            "mean_gain": "best_fixed_gain",
        }
    )
    o = _groups(_networks(frame, networks))["oracle_gain"].mean().rename("oracle_gain")
    t = best.merge(o.reset_index(), on=GROUP, how="left")
    t["regret"] = regret(t["best_fixed_gain"], t["oracle_gain"])
    return _stratum_order(t)


def split_half(
    frame: pd.DataFrame, networks: pd.DataFrame | None = None, points: pd.DataFrame | None = None
) -> pd.DataFrame:
    """Split-half cross-validated oracle and fixed point per (condition, stratum).

    Columns: ``cv_oracle_gain``, ``cv_fixed_eta``, ``cv_fixed_decay``, ``cv_fixed_gain``,
    ``cv_regret``, ``oracle_gain`` and ``best_fixed_gain`` (in-sample, all episodes),
    ``advantage`` (= oracle - fixed), ``cv_advantage`` (= cv oracle - cv fixed) and
    ``cv_advantage_share`` (= cv_advantage / advantage; NaN when advantage <= 0).
    """
    n = _networks(frame, networks)
    pts = point_gains(frame) if points is None else points
    cvo = _groups(n)["cv_gain"].mean().rename("cv_oracle_gain").reset_index()
    cvf = _first_max(pts, GROUP, "mean_gain_odd")[[*GROUP, "eta", "decay", "mean_gain_even"]]
    cvf = cvf.rename(
        columns={
            "eta": "cv_fixed_eta",
            "decay": "cv_fixed_decay",
            "mean_gain_even": "cv_fixed_gain",
        }
    )
    ins = best_fixed(frame, n, pts)[[*GROUP, "oracle_gain", "best_fixed_gain"]]
    t = cvo.merge(cvf, on=GROUP).merge(ins, on=GROUP)
    t["cv_regret"] = regret(t["cv_fixed_gain"], t["cv_oracle_gain"])
    t["advantage"] = t["oracle_gain"] - t["best_fixed_gain"]
    t["cv_advantage"] = t["cv_oracle_gain"] - t["cv_fixed_gain"]
    adv = t["advantage"].where(t["advantage"] > 0)
    t["cv_advantage_share"] = t["cv_advantage"] / adv
    return _stratum_order(t)


def harm(frame: pd.DataFrame, scale: float = 500.0) -> pd.DataFrame:
    """Per (condition, stratum), over the (network, plastic point) pairs (eta != 0):
    ``n_plastic_pairs``, ``harm_rate`` (fraction with gain < 0), ``harm_mean_gain`` (mean
    gain of the harmed pairs) and ``harm_mean_normalised`` (that / ``scale``)."""
    p = prepare(frame)
    d = p[p["eta"] != 0]
    d = d.assign(harmed=d["gain"] < 0, harmed_gain=d["gain"].where(d["gain"] < 0))
    t = (
        _groups(d)
        .agg(
            n_plastic_pairs=("gain", "size"),
            harm_rate=("harmed", "mean"),
            harm_mean_gain=("harmed_gain", "mean"),
        )
        .reset_index()
    )
    t["harm_mean_normalised"] = t["harm_mean_gain"] / scale
    return _stratum_order(t)


def _d_from_sums(na, sa, qa, nh, sh, qh):
    """Pooled-SD Cohen's d (a minus h) from counts, sums and sums of squares (of values
    shifted near their mean); NaN when a group has < 2 values or the within-group spread
    is 0 (to rounding)."""
    with np.errstate(invalid="ignore", divide="ignore"):
        ssd = (qa - sa * sa / na) + (qh - sh * sh / nh)
        d = (sa / na - sh / nh) / np.sqrt(ssd / (na + nh - 2))
    ok = (na >= 2) & (nh >= 2) & (ssd > 1e-12 * (qa + qh))
    return np.where(ok, d, np.nan)


def _net_sums(codes: np.ndarray, x: np.ndarray, mask: np.ndarray, k: int) -> np.ndarray:
    """Per network (codes 0..k-1): count, sum and sum of squares of ``x[mask]``."""
    c, v = codes[mask], x[mask]
    return np.stack(
        [
            np.bincount(c, minlength=k).astype(np.float64),
            np.bincount(c, v, minlength=k),
            np.bincount(c, v * v, minlength=k),
        ],
        axis=1,
    )


def cohens_d(
    frame: pd.DataFrame, n_boot: int = 1000, seed: int = 0, ci: float = 0.95
) -> pd.DataFrame:
    """Anti-Hebbian (eta < 0) versus Hebbian (eta > 0) gains per (condition, stratum).

    Columns: ``n_anti`` / ``n_hebb`` (pairs), ``mean_gain_anti`` / ``mean_gain_hebb``,
    ``cohens_d`` (pooled SD, positive = anti-Hebbian better), ``d_ci_low`` /
    ``d_ci_high`` (percentile bootstrap over networks), ``mw_u`` / ``mw_p`` (two-sided
    Mann-Whitney U).
    """
    p = prepare(frame)
    p = p.loc[p["eta"] != 0, [*GROUP, "network_id", "eta", "gain"]]
    rows = []
    alpha = (1.0 - ci) / 2.0
    for key, g in _groups(p):
        gain = g["gain"].to_numpy()
        neg = (g["eta"] < 0).to_numpy()
        x = gain - gain.mean()  # shift for precise sums of squares (d is shift-invariant)
        codes, nets = pd.factorize(g["network_id"])
        k = len(nets)
        per_net = np.concatenate(
            [_net_sums(codes, x, neg, k), _net_sums(codes, x, ~neg, k)], axis=1
        )  # (k, 6): count, sum, sum of squares per group
        d = float(_d_from_sums(*per_net.sum(axis=0)))
        lo = hi = np.nan
        if k >= 2 and n_boot > 0 and np.isfinite(d):
            rng = np.random.default_rng(seed)
            boot = np.empty(n_boot)
            batch = max(1, int(1_000_000 // k))
            for b0 in range(0, n_boot, batch):
                b1 = min(n_boot, b0 + batch)
                idx = rng.integers(0, k, size=(b1 - b0, k))
                s = per_net[idx].sum(axis=1)  # (batch, 6)
                boot[b0:b1] = _d_from_sums(*s.T)
            if np.isfinite(boot).any():
                lo, hi = np.nanquantile(boot, [alpha, 1.0 - alpha])
        u = mw_p = np.nan
        a, h = gain[neg], gain[~neg]
        if len(a) and len(h) and np.ptp(gain) > 0:
            res = stats.mannwhitneyu(a, h, alternative="two-sided")
            u, mw_p = float(res.statistic), float(res.pvalue)
        rows.append(
            {
                **dict(zip(GROUP, key, strict=True)),
                "n_networks": k,
                "n_anti": int(neg.sum()),
                "n_hebb": int((~neg).sum()),
                "mean_gain_anti": a.mean() if len(a) else np.nan,
                "mean_gain_hebb": h.mean() if len(h) else np.nan,
                "cohens_d": d,
                "d_ci_low": lo,
                "d_ci_high": hi,
                "mw_u": u,
                "mw_p": mw_p,
            }
        )
    cols = [
        *GROUP,
        "n_networks",
        "n_anti",
        "n_hebb",
        "mean_gain_anti",
        "mean_gain_hebb",
        "cohens_d",
        "d_ci_low",
        "d_ci_high",
        "mw_u",
        "mw_p",
    ]
    return _stratum_order(pd.DataFrame(rows, columns=cols))


def _kruskal(values: np.ndarray, labels: np.ndarray) -> tuple[float, float, float, int]:
    """(H, epsilon^2 = H / (N - 1), p, number of levels) of ``values`` grouped by
    ``labels``; NaNs when undefined (one level, or all values equal)."""
    levels, codes = np.unique(labels, return_inverse=True)
    if len(levels) < 2 or len(values) < 3 or np.ptp(values) == 0:
        return np.nan, np.nan, np.nan, len(levels)
    order = np.argsort(codes, kind="stable")
    groups = np.split(values[order], np.cumsum(np.bincount(codes))[:-1])
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        h, pv = stats.kruskal(*groups)
    return float(h), float(h) / (len(values) - 1), float(pv), len(levels)


def kruskal_table(frame: pd.DataFrame) -> pd.DataFrame:
    """Kruskal-Wallis of the stratum's gains by eta level and by decay level, per
    (condition, stratum): ``n_pairs``, ``kw_eta_H``, ``eps2_eta``, ``kw_eta_p``,
    ``n_eta_levels`` and the same for decay (``kw_decay_H``, ``eps2_decay``, ...)."""
    p = prepare(frame)[[*GROUP, "eta", "decay", "gain"]]
    rows = []
    for key, g in _groups(p):
        gain = g["gain"].to_numpy()
        row = {**dict(zip(GROUP, key, strict=True)), "n_pairs": len(gain)}
        for factor in ("eta", "decay"):
            h, e2, pv, k = _kruskal(gain, g[factor].to_numpy())
            row |= {
                f"kw_{factor}_H": h,
                f"eps2_{factor}": e2,
                f"kw_{factor}_p": pv,
                f"n_{factor}_levels": k,
            }
        rows.append(row)
    cols = [*GROUP, "n_pairs"]
    for f in ("eta", "decay"):
        cols += [f"kw_{f}_H", f"eps2_{f}", f"kw_{f}_p", f"n_{f}_levels"]
    return _stratum_order(pd.DataFrame(rows, columns=cols))


def capture(
    frame: pd.DataFrame, ceiling: float = 500.0, networks: pd.DataFrame | None = None
) -> pd.DataFrame:
    """Ceiling-corrected capture per (condition, stratum): ``mean_headroom`` (mean of
    ``ceiling`` - baseline) and ``capture`` = mean oracle gain / mean headroom (NaN when the
    mean headroom is <= 0)."""
    n = _networks(frame, networks)
    n = n.assign(headroom=ceiling - n["baseline"])
    t = (
        _groups(n)
        .agg(mean_headroom=("headroom", "mean"), oracle_gain=("oracle_gain", "mean"))
        .reset_index()
    )
    t["capture"] = t["oracle_gain"] / t["mean_headroom"].where(t["mean_headroom"] > 0)
    return _stratum_order(t.drop(columns="oracle_gain"))


def transitions(
    frame: pd.DataFrame, top_threshold: float = 475.0, networks: pd.DataFrame | None = None
) -> pd.DataFrame:
    """Per (condition, stratum): ``transition_rate``, the fraction of networks whose mean
    reward at the oracle point is >= ``top_threshold``, and ``frac_baseline_top``, the
    fraction whose frozen mean reward (sweep seeds) already is."""
    n = _networks(frame, networks)
    n = n.assign(top=n["oracle_reward"] >= top_threshold, base_top=n["baseline"] >= top_threshold)
    t = (
        _groups(n)
        .agg(transition_rate=("top", "mean"), frac_baseline_top=("base_top", "mean"))
        .reset_index()
    )
    return _stratum_order(t)


def stratum_table(
    frame: pd.DataFrame,
    ceiling: float = 500.0,
    top_threshold: float = 475.0,
    scale: float = 500.0,
    n_boot: int = 1000,
    seed: int = 0,
    networks: pd.DataFrame | None = None,
    points: pd.DataFrame | None = None,
) -> pd.DataFrame:
    """All per-sweep statistics, one row per (condition, stratum): the columns of
    :func:`oracle_summary`, :func:`best_fixed`, :func:`split_half`, :func:`harm`,
    :func:`cohens_d`, :func:`kruskal_table`, :func:`capture` and :func:`transitions`."""
    p = prepare(frame)
    n = network_table(p) if networks is None else networks
    pts = point_gains(p) if points is None else points
    parts = [
        oracle_summary(p, n),
        best_fixed(p, n, pts).drop(columns="oracle_gain"),
        split_half(p, n, pts).drop(columns=["oracle_gain", "best_fixed_gain"]),
        harm(p, scale),
        cohens_d(p, n_boot, seed).drop(columns="n_networks"),
        kruskal_table(p),
        capture(p, ceiling, n),
        transitions(p, top_threshold, n),
    ]
    t = parts[0]
    for part in parts[1:]:
        t = t.merge(part, on=GROUP, how="left")
    return _stratum_order(t)
