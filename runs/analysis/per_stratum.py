"""Per-sweep statistics, one row per (condition, stratum), as the published numbers were
computed (``/work/shared/spec/STATISTICS.md`` sections 1-9): oracle and its bootstrap CI,
best fixed point and regret, split-half cross-validation, harm, Cohen's d, Kruskal-Wallis
epsilon^2, ceiling-corrected capture, oracle eta sign, all joined by :func:`stratum_table`;
and the stratum transition matrices (:func:`transitions`)."""

from __future__ import annotations

import warnings
from typing import Any

import numpy as np
import pandas as pd
from scipy import stats

from ...envs.tasks import STRATA
from .per_network import _networks, network_table
from .preparing import GROUP, _first_max, _groups, _stratum_order, prepare

CARTPOLE_BOUNDS = (200.0, 350.0, 450.0, 475.0)  # envs.tasks: lower bounds of STRATA[1:]
HARM_THRESHOLD = -0.01  # delta fitness (D / scale) below this is harm
SEVERE_THRESHOLD = -0.05

# --------------------------------------------------------------------------- per stratum


def point_gains(frame: pd.DataFrame, scale: float = 500.0) -> pd.DataFrame:
    """Per (condition, stratum, eta, decay): ``n_networks``, ``mean_gain``, ``sd_gain``,
    ``mean_gain_odd``, ``mean_gain_even``, ``mean_gain_phase1`` / ``mean_gain_phase2`` /
    ``mean_dw_phase2`` (non-stationary sweeps), ``frac_harmed`` (gain / ``scale`` < -0.01,
    the harm threshold), ``frac_improved`` (gain > 0) and ``plastic`` (eta != 0). The
    heatmap's cells and the fixed-point candidates, in ascending (eta, decay) order."""
    p = prepare(frame)
    d = p.assign(harmed=p["gain"] / scale < HARM_THRESHOLD, improved=p["gain"] > 0)
    t = (
        _groups(d, [*GROUP, "eta", "decay"])
        .agg(
            n_networks=("gain", "size"),
            mean_gain=("gain", "mean"),
            sd_gain=("gain", "std"),
            mean_gain_odd=("gain_odd", "mean"),
            mean_gain_even=("gain_even", "mean"),
            mean_gain_phase1=("gain_phase1", "mean"),
            mean_gain_phase2=("gain_phase2", "mean"),
            mean_dw_phase2=("dw_phase2", "mean"),
            frac_harmed=("harmed", "mean"),
            frac_improved=("improved", "mean"),
        )
        .reset_index()
    )
    t["plastic"] = t["eta"] != 0
    return _stratum_order(t, [*GROUP, "eta", "decay"])


def oracle_summary(frame: pd.DataFrame, networks: pd.DataFrame | None = None) -> pd.DataFrame:
    """Per (condition, stratum): ``n_networks``, ``baseline_mean`` (of the oracle rows),
    ``oracle_gain`` (mean O(n)), ``oracle_gain_sd``, ``frac_improved`` (O(n) > 0, strict),
    ``n_improved``, and the oracle eta sign (STATISTICS.md 9):

    * ``frac_oracle_eta_neg`` / ``_zero`` / ``_pos`` and ``n_oracle_eta_*``: the T18 rule
      over all networks (a network with O(n) = 0 has oracle eta 0; frac zero = 1 - frac
      improved when the grid has eta = 0 points);
    * ``n_oracle_eta_neg_improved`` / ``_pos_improved``: over the networks with O(n) > 0
      only (the Acrobot "151 anti vs 185 Hebbian" rule);
    * ``n_oracle_eta_neg_file`` / ``_zero_file`` / ``_pos_file``: the sign of the first
      maximal row in file order (the random-RNN T4a rule).
    """
    n = _networks(frame, networks)
    improved = n["oracle_gain"] > 0
    sign, sign_file = n["oracle_sign"], n["oracle_sign_file"]
    d = n.assign(
        improved=improved,
        neg=sign < 0,
        zero=sign == 0,
        pos=sign > 0,
        neg_i=(sign < 0) & improved,
        pos_i=(sign > 0) & improved,
        neg_f=sign_file < 0,
        zero_f=sign_file == 0,
        pos_f=sign_file > 0,
    )
    t = (
        _groups(d)
        .agg(
            n_networks=("network_id", "size"),
            baseline_mean=("baseline", "mean"),
            oracle_gain=("oracle_gain", "mean"),
            oracle_gain_sd=("oracle_gain", "std"),
            frac_improved=("improved", "mean"),
            n_improved=("improved", "sum"),
            frac_oracle_eta_neg=("neg", "mean"),
            frac_oracle_eta_zero=("zero", "mean"),
            frac_oracle_eta_pos=("pos", "mean"),
            n_oracle_eta_neg=("neg", "sum"),
            n_oracle_eta_zero=("zero", "sum"),
            n_oracle_eta_pos=("pos", "sum"),
            n_oracle_eta_neg_improved=("neg_i", "sum"),
            n_oracle_eta_pos_improved=("pos_i", "sum"),
            n_oracle_eta_neg_file=("neg_f", "sum"),
            n_oracle_eta_zero_file=("zero_f", "sum"),
            n_oracle_eta_pos_file=("pos_f", "sum"),
        )
        .reset_index()
    )
    return _stratum_order(t)


def oracle_eta_distribution(
    frame: pd.DataFrame, networks: pd.DataFrame | None = None
) -> pd.DataFrame:
    """Per (condition, stratum, eta level): ``n_networks`` whose oracle eta is that level
    (T18 rule: 0 for a network whose maximum an eta = 0 point attains), ``fraction`` of the
    stratum's networks, and ``n_improved`` / ``fraction_improved`` (the same over networks
    with O(n) > 0)."""
    n = _networks(frame, networks)
    n = n.assign(
        improved=n["oracle_gain"] > 0,
        level=np.where(n["oracle_sign"] == 0, 0.0, n["oracle_eta"]),
    )
    t = (
        _groups(n, [*GROUP, "level"])
        .agg(n_networks=("network_id", "size"), n_improved=("improved", "sum"))
        .reset_index()
    )
    t = t.rename(columns={"level": "eta"})
    tot = _groups(t).transform("sum")
    t["fraction"] = t["n_networks"] / tot["n_networks"]
    with np.errstate(invalid="ignore", divide="ignore"):
        t["fraction_improved"] = t["n_improved"] / tot["n_improved"].where(tot["n_improved"] > 0)
    return _stratum_order(t, [*GROUP, "eta"])


def regret(fixed_gain: Any, oracle_gain: Any) -> Any:
    """``1 - fixed / oracle``; NaN (the paper's "---") where the oracle mean gain is <= 0
    or either is NaN (STATISTICS.md 2)."""
    f = np.asarray(fixed_gain, dtype=np.float64)
    o = np.asarray(oracle_gain, dtype=np.float64)
    with np.errstate(invalid="ignore", divide="ignore"):
        r = np.where(o > 0, 1.0 - f / np.where(o > 0, o, 1.0), np.nan)
    r = np.where(np.isnan(o) | np.isnan(f), np.nan, r)
    return r if r.ndim else float(r)


def best_fixed(
    frame: pd.DataFrame, networks: pd.DataFrame | None = None, points: pd.DataFrame | None = None
) -> pd.DataFrame:
    """Per (condition, stratum): the best fixed point c*(s) = argmax over the grid (eta = 0
    cells included) of the stratum's mean gain, ties to the first in ascending (eta,
    lambda): ``best_fixed_eta`` / ``best_fixed_decay`` / ``best_fixed_plastic``, its mean
    gain ``best_fixed_gain``, the mean ``oracle_gain`` and the ``regret``."""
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


def _percentile_boot(rng: np.random.Generator, values: np.ndarray, n_boot: int) -> np.ndarray:
    """``n_boot`` means of resamples with replacement: the draws of the published loop of
    ``rng.choice(values, size=len(values), replace=True)`` (``choice`` draws
    ``integers(0, n, size)``; batched here, the same stream: tested)."""
    n = len(values)
    out = np.empty(n_boot)
    step = max(1, 65_536 // n)
    for b0 in range(0, n_boot, step):
        b1 = min(n_boot, b0 + step)
        out[b0:b1] = values[rng.integers(0, n, size=(b1 - b0, n))].mean(axis=1)
    return out


def oracle_ci(
    frame: pd.DataFrame,
    networks: pd.DataFrame | None = None,
    points: pd.DataFrame | None = None,
    n_boot: int = 10_000,
    seed: int = 42,
) -> pd.DataFrame:
    """95% percentile-bootstrap CIs of the best fixed gain and the oracle gain per
    (condition, stratum), STATISTICS.md 1: one ``numpy.random.default_rng(seed)`` per
    stratum, ``n_boot`` resamples of the best-fixed cell's rows (file order), then
    ``n_boot`` of the per-network O(n) (ascending network id). Columns ``fixed_ci_low`` /
    ``fixed_ci_high`` / ``oracle_ci_low`` / ``oracle_ci_high``; NaN when ``n_boot`` is 0."""
    p = prepare(frame)
    n = _networks(p, networks)
    best = best_fixed(p, n, points)
    rows = []
    for rec in best.to_dict("records"):
        key = {k: rec[k] for k in GROUP}
        out = {**key, "fixed_ci_low": np.nan, "fixed_ci_high": np.nan}
        out |= {"oracle_ci_low": np.nan, "oracle_ci_high": np.nan}
        if n_boot > 0:
            rng = np.random.default_rng(seed)
            sel = (
                (p["condition"] == rec["condition"])
                & (p["stratum"] == rec["stratum"])
                & (p["eta"] == rec["best_fixed_eta"])
                & (p["decay"] == rec["best_fixed_decay"])
            )
            cell = p.loc[sel, "gain"].to_numpy(np.float64)
            nets = n[(n["condition"] == rec["condition"]) & (n["stratum"] == rec["stratum"])]
            o = nets.sort_values("network_id")["oracle_gain"].to_numpy(np.float64)
            if len(cell):
                out["fixed_ci_low"], out["fixed_ci_high"] = np.percentile(
                    _percentile_boot(rng, cell, n_boot), [2.5, 97.5]
                )
            if len(o):
                out["oracle_ci_low"], out["oracle_ci_high"] = np.percentile(
                    _percentile_boot(rng, o, n_boot), [2.5, 97.5]
                )
        rows.append(out)
    cols = [*GROUP, "fixed_ci_low", "fixed_ci_high", "oracle_ci_low", "oracle_ci_high"]
    return _stratum_order(pd.DataFrame(rows, columns=cols))


def split_half(
    frame: pd.DataFrame, networks: pd.DataFrame | None = None, points: pd.DataFrame | None = None
) -> pd.DataFrame:
    """Split-half cross-validation per (condition, stratum) (STATISTICS.md 6, the project's
    rule: the published script is not known). Odd-numbered episodes (seeds 42, 44, ..)
    choose, even-numbered ones score.

    * ``cv_transfer`` ("advantage kept") = sum_n D_even(n, c_odd(n)) / sum_n max_c
      D_even(n, c) over the networks with O(n) > 0 (``cv_n_networks``), c_odd(n) the first
      row in file order maximising D_odd; ``cv_noise`` = 1 - ``cv_transfer``;
    * extra (project) columns: ``cv_oracle_gain`` (mean over all networks of the even-half
      gain at c_odd), ``cv_fixed_eta`` / ``cv_fixed_decay`` / ``cv_fixed_gain`` (the
      odd-half best fixed point and its even-half mean gain), ``cv_regret``,
      ``advantage`` / ``cv_advantage`` (oracle - fixed, all episodes / cross-validated) and
      ``cv_advantage_share`` (their ratio, NaN when ``advantage`` <= 0);
    * ``cv_available``: False on a sweep without per-episode lists (an imported published
      sweep): every other column is NaN there.
    """
    p = prepare(frame)
    n = _networks(p, networks)
    pts = point_gains(p) if points is None else points
    avail = _groups(p)["per_episode"].all().rename("cv_available").reset_index()
    pos = n[n["oracle_gain"] > 0]
    tr = (
        _groups(pos)
        .agg(
            cv_n_networks=("network_id", "size"),
            kept=("cv_gain", "sum"),
            best=("cv_best_even", "sum"),
        )
        .reset_index()
    )
    with np.errstate(invalid="ignore", divide="ignore"):
        tr["cv_transfer"] = tr.pop("kept") / tr.pop("best").where(lambda b: b != 0)
    tr["cv_noise"] = 1.0 - tr["cv_transfer"]
    cvo = _groups(n)["cv_gain"].mean().rename("cv_oracle_gain").reset_index()
    cvf = _first_max(pts, GROUP, "mean_gain_odd")[[*GROUP, "eta", "decay", "mean_gain_even"]]
    cvf = cvf.rename(
        columns={
            "eta": "cv_fixed_eta",
            "decay": "cv_fixed_decay",
            "mean_gain_even": "cv_fixed_gain",
        }
    )
    ins = best_fixed(p, n, pts)[[*GROUP, "oracle_gain", "best_fixed_gain"]]
    t = (
        avail.merge(cvo, on=GROUP, how="left")
        .merge(tr, on=GROUP, how="left")
        .merge(cvf, on=GROUP, how="left")
        .merge(ins, on=GROUP, how="left")
    )
    t["cv_regret"] = regret(t["cv_fixed_gain"], t["cv_oracle_gain"])
    t["advantage"] = t["oracle_gain"] - t["best_fixed_gain"]
    t["cv_advantage"] = t["cv_oracle_gain"] - t["cv_fixed_gain"]
    adv = t["advantage"].where(t["advantage"] > 0)
    t["cv_advantage_share"] = t["cv_advantage"] / adv
    t["cv_n_networks"] = t["cv_n_networks"].fillna(0).astype(np.int64)
    off = ~t["cv_available"].astype(bool)
    for c in t.columns:
        if c.startswith("cv_") and c not in ("cv_available", "cv_n_networks"):
            t.loc[off, c] = np.nan
    return _stratum_order(t)


def harm(frame: pd.DataFrame, scale: float = 500.0) -> pd.DataFrame:
    """Harm per (condition, stratum) over the rows with eta != 0 (every lambda),
    STATISTICS.md 4: ``n_plastic_pairs``, ``harm_rate`` (share with delta fitness = gain /
    ``scale`` < -0.01, i.e. a loss of more than 5 reward on CartPole), ``severe_harm_rate``
    (< -0.05), the worst configuration (the eta != 0 cell with the lowest mean gain, ties:
    first in ascending (eta, lambda)) ``worst_eta`` / ``worst_decay`` / ``worst_gain`` and
    ``normalised_harm`` (= worst_gain / ``scale``, the paper's "normalised harm")."""
    p = prepare(frame)
    d = p[p["eta"] != 0]
    fit = d["gain"] / scale
    d = d.assign(harmed=fit < HARM_THRESHOLD, severe=fit < SEVERE_THRESHOLD)
    t = (
        _groups(d)
        .agg(
            n_plastic_pairs=("gain", "size"),
            harm_rate=("harmed", "mean"),
            severe_harm_rate=("severe", "mean"),
        )
        .reset_index()
    )
    cells = _groups(d, [*GROUP, "eta", "decay"])["gain"].mean().reset_index()
    cells = _stratum_order(cells, [*GROUP, "eta", "decay"]).assign(neg=lambda c: -c["gain"])
    worst = _first_max(cells, GROUP, "neg")[[*GROUP, "eta", "decay", "gain"]]
    worst = worst.rename(columns={"eta": "worst_eta", "decay": "worst_decay", "gain": "worst_gain"})
    t = t.merge(worst, on=GROUP, how="left")
    t["normalised_harm"] = t["worst_gain"] / scale
    return _stratum_order(t)


def _pooled_d(ma, va, na, mh, vh, nh):
    """Pooled-SD Cohen's d (a minus h) with sample variances; 0 where the pooled SD is 0."""
    with np.errstate(invalid="ignore", divide="ignore"):
        sp = np.sqrt(((na - 1) * va + (nh - 1) * vh) / (na + nh - 2))
        d = (ma - mh) / sp
    return np.where(sp == 0, 0.0, d)


def _d_from_sums(na, sa, qa, nh, sh, qh):
    """Pooled-SD Cohen's d (a minus h) from counts, sums and sums of squares (of values
    shifted near their mean); NaN when a group has < 2 values, 0 when the within-group
    spread is 0 (to rounding)."""
    with np.errstate(invalid="ignore", divide="ignore"):
        ssd = (qa - sa * sa / na) + (qh - sh * sh / nh)
        d = (sa / na - sh / nh) / np.sqrt(ssd / (na + nh - 2))
    d = np.where(ssd > 1e-12 * (qa + qh), d, 0.0)
    return np.where((na >= 2) & (nh >= 2), d, np.nan)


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


def _row_boot(rng: np.random.Generator, a: np.ndarray, h: np.ndarray, n_boot: int) -> np.ndarray:
    """Cohen's d of ``n_boot`` resamples: A rows and H rows each with replacement,
    independently (networks ignored). Moments from sums of values shifted by their
    group's mean (d and the variances are shift-invariant)."""
    out = np.empty(n_boot)
    a0, h0 = a - a.mean(), h - h.mean()
    na, nh = len(a), len(h)
    batch = max(1, int(4_000_000 // max(na, nh)))
    for b0 in range(0, n_boot, batch):
        b1 = min(n_boot, b0 + batch)
        moments = []
        for x, k in ((a0, na), (h0, nh)):
            xs = x.take(rng.integers(0, k, size=(b1 - b0, k), dtype=np.int32))
            s1 = xs.sum(axis=1)
            ss = np.einsum("ij,ij->i", xs, xs) - s1 * s1 / k
            moments.append((s1 / k, np.maximum(ss, 0.0) / (k - 1) if k > 1 else 0.0 * s1))
        (ma, va), (mh, vh) = moments
        out[b0:b1] = _pooled_d(ma + a.mean(), va, na, mh + h.mean(), vh, nh)
    return out


def _d_value(a: np.ndarray, h: np.ndarray) -> float:
    if len(a) == 0 or len(h) == 0 or len(a) + len(h) < 3:
        return np.nan
    if np.ptp(a) == 0 and np.ptp(h) == 0:
        return 0.0  # pooled SD 0 (exactly, not to rounding)
    va = a.var(ddof=1) if len(a) > 1 else 0.0
    vh = h.var(ddof=1) if len(h) > 1 else 0.0
    return float(_pooled_d(a.mean(), va, len(a), h.mean(), vh, len(h)))


def cohens_d(
    frame: pd.DataFrame,
    n_boot: int = 10_000,
    seed: int = 0,
    ci: float = 0.95,
    max_rows: int = 60_000,
    cluster_boot: int = 1_000,
) -> pd.DataFrame:
    """Anti-Hebbian (eta < 0) versus Hebbian (eta > 0) per (condition, stratum),
    STATISTICS.md 3. The units are ROWS (network x point), eta = 0 rows dropped.

    Columns: ``n_networks``, ``n_anti`` / ``n_hebb`` (rows), ``mean_gain_anti`` /
    ``mean_gain_hebb``, ``cohens_d`` = (mean A - mean H) / pooled SD (sample variances;
    positive = anti-Hebbian better; 0 when the pooled SD is 0), ``welch_t`` / ``welch_p``
    (two-sided Welch t-test on the same rows), ``d_ci_low`` / ``d_ci_high`` (percentile
    bootstrap, ``numpy.random.default_rng(seed)`` per group, ``n_boot`` resamples of the A
    rows and the H rows independently; not computed, NaN, for a group of more than
    ``max_rows`` rows: the paper has no CI for MorphoNAS d), and two extra columns that
    are not the paper's: ``d_ci_low_networks`` / ``d_ci_high_networks`` (a network-cluster
    bootstrap, ``min(n_boot, cluster_boot)`` resamples: a network's rows move together)
    and ``mw_p`` (Mann-Whitney U, two-sided).
    """
    p = prepare(frame)
    p = p.loc[p["eta"] != 0, [*GROUP, "network_id", "eta", "gain"]]
    rows = []
    alpha = (1.0 - ci) / 2.0
    for key, g in _groups(p):
        gain = g["gain"].to_numpy(np.float64)
        neg = (g["eta"] < 0).to_numpy()
        a, h = gain[neg], gain[~neg]
        d = _d_value(a, h)
        lo = hi = lo_n = hi_n = np.nan
        if n_boot > 0 and np.isfinite(d) and len(gain) <= max_rows:
            boot = _row_boot(np.random.default_rng(seed), a, h, n_boot)
            lo, hi = np.nanquantile(boot, [alpha, 1.0 - alpha])
        codes, nets = pd.factorize(g["network_id"])
        k = len(nets)
        n_cluster = min(n_boot, cluster_boot)
        if k >= 2 and n_cluster > 0 and np.isfinite(d):
            x = gain - gain.mean()  # shift for precise sums of squares (d is shift-invariant)
            per_net = np.concatenate(
                [_net_sums(codes, x, neg, k), _net_sums(codes, x, ~neg, k)], axis=1
            )  # (k, 6): count, sum, sum of squares per group
            rng = np.random.default_rng(seed)
            boot = np.empty(n_cluster)
            batch = max(1, int(1_000_000 // k))
            for b0 in range(0, n_cluster, batch):
                b1 = min(n_cluster, b0 + batch)
                s = per_net[rng.integers(0, k, size=(b1 - b0, k))].sum(axis=1)
                boot[b0:b1] = _d_from_sums(*s.T)
            if np.isfinite(boot).any():
                lo_n, hi_n = np.nanquantile(boot, [alpha, 1.0 - alpha])
        t = welch_p = mw_p = np.nan
        if len(a) >= 2 and len(h) >= 2 and (np.ptp(a) > 0 or np.ptp(h) > 0):
            with warnings.catch_warnings():  # nearly identical values: scipy warns
                warnings.simplefilter("ignore", RuntimeWarning)
                res = stats.ttest_ind(a, h, equal_var=False)
            t, welch_p = float(res.statistic), float(res.pvalue)
        if len(a) and len(h) and np.ptp(gain) > 0:
            mw_p = float(stats.mannwhitneyu(a, h, alternative="two-sided").pvalue)
        rows.append(
            {
                **dict(zip(GROUP, key, strict=True)),
                "n_networks": k,
                "n_anti": len(a),
                "n_hebb": len(h),
                "mean_gain_anti": a.mean() if len(a) else np.nan,
                "mean_gain_hebb": h.mean() if len(h) else np.nan,
                "cohens_d": d,
                "welch_t": t,
                "welch_p": welch_p,
                "d_ci_low": lo,
                "d_ci_high": hi,
                "d_ci_low_networks": lo_n,
                "d_ci_high_networks": hi_n,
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
        "welch_t",
        "welch_p",
        "d_ci_low",
        "d_ci_high",
        "d_ci_low_networks",
        "d_ci_high_networks",
        "mw_p",
    ]
    return _stratum_order(pd.DataFrame(rows, columns=cols))


def _kruskal(values: np.ndarray, labels: np.ndarray) -> tuple[float, float, float, int]:
    """(H, epsilon^2 = H / (N - 1), p, number of levels) of ``values`` grouped by
    ``labels`` (scipy's tie-corrected H); NaNs when undefined (one level, or all values
    equal)."""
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
    """Kruskal-Wallis of the stratum's gains over its eta != 0 rows (STATISTICS.md 7, not
    pinned: the authors' eta / lambda ANOVAs use eta != 0 rows), grouped by eta level and
    by decay level, per (condition, stratum): ``n_pairs``, ``kw_eta_H``, ``eps2_eta``
    (= H / (N - 1)), ``kw_eta_p``, ``n_eta_levels`` and the same for decay."""
    p = prepare(frame)
    p = p.loc[p["eta"] != 0, [*GROUP, "eta", "decay", "gain"]]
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


def capture_gain(gain: Any, baseline: Any, ceiling: float = 500.0, floor: float = 8.0) -> Any:
    """A network's ceiling-corrected gain g (STATISTICS.md 5) from its oracle row's gain D
    and baseline b: b is clipped to [floor + 1e-6, ceiling - 1e-6]; g = D / max(ceiling -
    b, 1e-6) for D > 0, 0 for D = 0, D / (b - floor) for D < 0."""
    d = np.asarray(gain, dtype=np.float64)
    b = np.clip(np.asarray(baseline, dtype=np.float64), floor + 1e-6, ceiling - 1e-6)
    with np.errstate(invalid="ignore", divide="ignore"):
        g = np.where(
            d > 0, d / np.maximum(ceiling - b, 1e-6), np.where(d < 0, d / (b - floor), 0.0)
        )
    g = np.where(np.isnan(d), np.nan, g)
    return g if g.ndim else float(g)


def capture(
    frame: pd.DataFrame,
    ceiling: float = 500.0,
    networks: pd.DataFrame | None = None,
    floor: float = 8.0,
) -> pd.DataFrame:
    """Ceiling-corrected capture per (condition, stratum): ``capture`` = the mean over ALL
    the stratum's networks (no gain and no headroom count as 0) of each network's
    :func:`capture_gain` at its oracle row (the first row attaining O(n), whose baseline is
    used); ``mean_headroom`` (mean of ceiling - clipped baseline) for reference. Ceiling
    / floor: CartPole 500 / 8, Acrobot -75 / -500."""
    n = _networks(frame, networks)
    b = np.clip(n["baseline"].to_numpy(np.float64), floor + 1e-6, ceiling - 1e-6)
    n = n.assign(
        headroom=ceiling - b,
        g=capture_gain(n["oracle_gain"], n["baseline"], ceiling, floor),
    )
    t = _groups(n).agg(mean_headroom=("headroom", "mean"), capture=("g", "mean")).reset_index()
    return _stratum_order(t)


def stratum_of(rewards: Any, bounds: tuple[float, ...] = CARTPOLE_BOUNDS) -> np.ndarray:
    """The STRATA label of each mean reward (a bound belongs to the upper stratum)."""
    r = np.asarray(rewards, dtype=np.float64)
    return np.asarray(STRATA, dtype=object)[np.searchsorted(np.asarray(bounds), r, side="right")]


def transitions(
    frame: pd.DataFrame,
    bounds: tuple[float, ...] = CARTPOLE_BOUNDS,
    networks: pd.DataFrame | None = None,
    points: pd.DataFrame | None = None,
) -> pd.DataFrame:
    """Stratum transition matrices, STATISTICS.md 8, per condition and ``kind``:

    * ``oracle``: each network's eta != 0 oracle row (can demote a Perfect network);
    * ``best_fixed``: per pool stratum s(n), the eta != 0 cell with the highest mean gain
      (ties: ascending (eta, lambda)), each network of s at that cell.

    From = the stratum of the row's baseline mean reward (the sweep's seeds, so networks
    are regrouped, not the pool stratum), To = the stratum of baseline + gain. One row per
    (condition, kind, from_stratum, to_stratum) over all STRATA pairs: ``count`` and
    ``fraction`` (= count / the From row's total, 0 for an empty From row).
    """
    p = prepare(frame)
    n = _networks(p, networks)
    pts = point_gains(p) if points is None else points
    parts = []
    o = n.dropna(subset=["plastic_oracle_gain"])
    parts.append(
        pd.DataFrame(
            {
                "condition": o["condition"].astype(str).to_numpy(),
                "kind": "oracle",
                "from_stratum": stratum_of(o["plastic_oracle_baseline"], bounds),
                "to_stratum": stratum_of(
                    o["plastic_oracle_baseline"] + o["plastic_oracle_gain"], bounds
                ),
            }
        )
    )
    cells = _first_max(pts[pts["plastic"].astype(bool)], GROUP, "mean_gain")[
        [*GROUP, "eta", "decay"]
    ]
    rows = p[p["eta"] != 0].merge(cells, on=[*GROUP, "eta", "decay"])
    parts.append(
        pd.DataFrame(
            {
                "condition": rows["condition"].astype(str).to_numpy(),
                "kind": "best_fixed",
                "from_stratum": stratum_of(rows["baseline"], bounds),
                "to_stratum": stratum_of(rows["baseline"] + rows["gain"], bounds),
            }
        )
    )
    d = pd.concat(parts, ignore_index=True)
    counts = d.groupby(["condition", "kind", "from_stratum", "to_stratum"]).size()
    conds = sorted(d["condition"].unique())
    full = pd.MultiIndex.from_product(
        [conds, ["oracle", "best_fixed"], list(STRATA), list(STRATA)],
        names=["condition", "kind", "from_stratum", "to_stratum"],
    )
    t = counts.reindex(full, fill_value=0).rename("count").reset_index()
    tot = t.groupby(["condition", "kind", "from_stratum"])["count"].transform("sum")
    t["fraction"] = np.where(tot > 0, t["count"] / tot.where(tot > 0, 1), 0.0)
    order = {s: i for i, s in enumerate(STRATA)}
    t = t.assign(_f=t["from_stratum"].map(order), _t=t["to_stratum"].map(order))
    t = t.sort_values(["condition", "kind", "_f", "_t"], kind="stable")
    return t.drop(columns=["_f", "_t"]).reset_index(drop=True)


def stratum_table(
    frame: pd.DataFrame,
    ceiling: float = 500.0,
    top_threshold: float = 475.0,
    scale: float = 500.0,
    n_boot: int = 10_000,
    seed: int = 0,
    networks: pd.DataFrame | None = None,
    points: pd.DataFrame | None = None,
    floor: float = 8.0,
    oracle_boot: int | None = None,
    d_max_rows: int = 60_000,
) -> pd.DataFrame:
    """All per-sweep statistics, one row per (condition, stratum): the columns of
    :func:`oracle_summary`, :func:`oracle_ci` (``oracle_boot`` resamples, default
    ``n_boot``, seed 42 as published), :func:`best_fixed`, :func:`split_half`,
    :func:`harm`, :func:`cohens_d` (``n_boot`` resamples, ``seed``), :func:`kruskal_table`
    and :func:`capture`. ``top_threshold`` is kept for callers; the transitions are
    :func:`transitions`."""
    del top_threshold  # the transition matrices (transitions()) replaced "reach top"
    p = prepare(frame)
    n = network_table(p) if networks is None else networks
    pts = point_gains(p, scale) if points is None else points
    parts = [
        oracle_summary(p, n),
        oracle_ci(p, n, pts, n_boot if oracle_boot is None else oracle_boot),
        best_fixed(p, n, pts).drop(columns="oracle_gain"),
        split_half(p, n, pts).drop(columns=["oracle_gain", "best_fixed_gain"]),
        harm(p, scale),
        cohens_d(p, n_boot, seed, max_rows=d_max_rows).drop(columns="n_networks"),
        kruskal_table(p),
        capture(p, ceiling, n, floor),
    ]
    t = parts[0]
    for part in parts[1:]:
        t = t.merge(part, on=GROUP, how="left")
    return _stratum_order(t)
