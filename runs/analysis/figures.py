"""Figures of the sweep analysis (matplotlib, Agg). One function per figure; each takes
tables computed by :mod:`runs.analysis` (every number drawn comes from them), writes a
PNG to ``path`` and returns the path."""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import pandas as pd  # noqa: E402
from matplotlib.colors import Normalize  # noqa: E402

from ...envs.tasks import STRATA  # noqa: E402

LABELS = {
    "weak": "Weak",
    "low_mid": "Low-mid",
    "high_mid": "High-mid",
    "near_perfect": "Near-perf.",
    "perfect": "Perfect",
}


def _present(values) -> list[str]:
    """The strata among ``values`` in spec order (unknown labels after, sorted)."""
    seen = {str(v) for v in pd.Series(values).dropna()}
    return [s for s in STRATA if s in seen] + sorted(seen - set(STRATA))


def _label(stratum: str) -> str:
    return LABELS.get(stratum, stratum)


def stars(p: float) -> str:
    """``***`` p < 0.001, ``**`` < 0.01, ``*`` < 0.05, ``ns`` otherwise, ``""`` for NaN."""
    if p is None or not np.isfinite(p):
        return ""
    return "***" if p < 1e-3 else "**" if p < 1e-2 else "*" if p < 0.05 else "ns"


def _save(fig, path: str | Path) -> Path:
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path


def _level(v: float) -> str:
    return "0" if v == 0 else f"{v:g}"


def heatmap_figure(
    points: pd.DataFrame,
    stratum: str,
    path: str | Path,
    value: str = "mean_gain",
    title: str | None = None,
) -> Path:
    """Mean delta-r over the (eta x lambda) grid of one stratum: eta rows (ascending, top
    to bottom), lambda columns, a diverging map centred at 0, every cell annotated.
    ``points``: :func:`analysis.point_gains` rows (one condition)."""
    d = points[points["stratum"].astype(str) == stratum]
    grid = d.pivot_table(index="eta", columns="decay", values=value, aggfunc="mean")
    grid = grid.sort_index().sort_index(axis=1)
    z = grid.to_numpy(np.float64)
    lim = float(np.nanmax(np.abs(z))) if np.isfinite(z).any() else 1.0
    lim = lim if lim > 0 else 1.0
    n_eta, n_dec = z.shape
    fig, ax = plt.subplots(figsize=(1.1 * n_dec + 2.2, 0.32 * n_eta + 1.6))
    im = ax.imshow(np.ma.masked_invalid(z), cmap="RdBu", norm=Normalize(-lim, lim), aspect="auto")
    size = 8 if n_eta <= 16 else 6
    fmt = "+.1f" if lim >= 1 else "+.2f" if lim >= 0.01 else "+.1e"
    for i in range(n_eta):
        for j in range(n_dec):
            if np.isfinite(z[i, j]):
                ax.text(
                    j,
                    i,
                    format(z[i, j], fmt),
                    ha="center",
                    va="center",
                    fontsize=size,
                    color="white" if abs(z[i, j]) > 0.6 * lim else "black",
                )
    ax.set_xticks(range(n_dec), [_level(v) for v in grid.columns], rotation=45)
    ax.set_yticks(range(n_eta), [_level(v) for v in grid.index], fontsize=size)
    ax.set_xlabel("decay λ")
    ax.set_ylabel("learning rate η")
    ax.set_title(title or f"{_label(stratum)}: mean Δr")
    fig.colorbar(im, ax=ax, label="mean Δr")
    return _save(fig, path)


def cohens_d_figure(table: pd.DataFrame, path: str | Path, title: str | None = None) -> Path:
    """Horizontal bars of Cohen's d (anti-Hebbian - Hebbian, over rows) per stratum with
    the row-bootstrap CI whiskers and Welch t-test stars. ``table``: rows with
    ``stratum``, ``cohens_d``, ``d_ci_low``, ``d_ci_high`` and (optional) ``welch_p``, one
    condition."""
    strata = _present(table["stratum"])
    t = table.assign(stratum=table["stratum"].astype(str)).set_index("stratum").loc[strata]
    d = t["cohens_d"].to_numpy(np.float64)
    lo = t["d_ci_low"].to_numpy(np.float64)
    hi = t["d_ci_high"].to_numpy(np.float64)
    y = np.arange(len(strata))
    fig, ax = plt.subplots(figsize=(6, 0.6 * len(strata) + 1.5))
    colours = ["tab:blue" if v > 0 else "tab:pink" for v in np.nan_to_num(d)]
    ax.barh(y, np.nan_to_num(d), color=colours)
    err = np.array([np.where(np.isfinite(lo), d - lo, 0), np.where(np.isfinite(hi), hi - d, 0)])
    ax.errorbar(
        np.nan_to_num(d), y, xerr=np.nan_to_num(np.abs(err)), fmt="none", ecolor="black", capsize=3
    )
    ps = t["welch_p"].to_numpy(np.float64) if "welch_p" in t else np.full(len(strata), np.nan)
    for yi, v, lo_i, hi_i, p in zip(y, d, lo, hi, ps, strict=True):
        if not np.isfinite(v):
            ax.text(0, yi, " n/a", va="center", fontsize=8)
            continue
        end = hi_i if v >= 0 else lo_i
        x = end if np.isfinite(end) else v
        ax.text(
            x,
            yi,
            f" {v:+.2f} {stars(p)} ",
            va="center",
            fontsize=8,
            ha="left" if v >= 0 else "right",
        )
    ax.axvline(0, color="black", lw=0.8)
    ax.set_yticks(y, [_label(s) for s in strata])
    ax.set_xlabel("Cohen's d over rows (positive = anti-Hebbian better)")
    ax.set_title(title or "Anti-Hebbian vs Hebbian")
    return _save(fig, path)


def adaptation_premium_figure(
    table: pd.DataFrame, path: str | Path, group: str = "condition", title: str | None = None
) -> Path:
    """Grouped bars of the mean adaptation premium by stratum, one bar per ``group``
    value (variant / condition), with Wilcoxon stars (the published stars). ``table``: the
    per-stratum frame of :func:`analysis.adaptation_premium`."""
    strata = _present(table["stratum"])
    groups = list(dict.fromkeys(table[group].astype(str)))
    x = np.arange(len(strata))
    width = 0.8 / max(1, len(groups))
    fig, ax = plt.subplots(figsize=(max(5.0, 1.6 * len(strata) + 2), 4))
    for k, g in enumerate(groups):
        t = table[table[group].astype(str) == g]
        t = t.assign(stratum=t["stratum"].astype(str)).set_index("stratum").reindex(strata)
        v = t["premium_mean"].to_numpy(np.float64)
        xs = x - 0.4 + width * (k + 0.5)
        ax.bar(xs, np.nan_to_num(v), width, label=g)
        for xi, vi, p in zip(xs, v, t["wilcoxon_p"].to_numpy(np.float64), strict=True):
            if np.isfinite(vi):
                ax.text(
                    xi,
                    vi,
                    f"{vi:+.1f}\n{stars(p)}",
                    ha="center",
                    va="bottom" if vi >= 0 else "top",
                    fontsize=7,
                )
    ax.axhline(0, color="black", lw=0.8)
    ax.set_xticks(x, [_label(s) for s in strata])
    ax.set_ylabel("adaptation premium (reward)")
    ax.set_title(
        title or "Adaptation premium\n(non-stationary oracle - full static-grid oracle Δr)"
    )
    ax.legend(fontsize=8)
    ax.margins(y=0.2)
    return _save(fig, path)


def unsolved_figure(
    curves: pd.DataFrame,
    path: str | Path,
    switch_step: float | None = None,
    title: str | None = None,
) -> Path:
    """Fraction of episodes unsolved over time per stratum: solid = per-network oracle
    plasticity, dashed = frozen baseline, a vertical line at ``switch_step``. ``curves``:
    :func:`analysis.unsolved_fraction` rows of one condition."""
    fig, ax = plt.subplots(figsize=(6.5, 4))
    for s in _present(curves["stratum"]):
        c = curves[curves["stratum"].astype(str) == s].sort_values("t")
        (line,) = ax.plot(
            c["t"],
            c["unsolved_oracle"],
            "-",
            drawstyle="steps-post",
            label=f"{_label(s)} plasticity",
        )
        ax.plot(
            c["t"],
            c["unsolved_baseline"],
            "--",
            color=line.get_color(),
            drawstyle="steps-post",
            label=f"{_label(s)} no plasticity",
        )
    if switch_step is not None and np.isfinite(switch_step):
        ax.axvline(
            switch_step, color="black", ls="--", lw=1, label=f"switch (step {switch_step:g})"
        )
    ax.set_xlabel("timestep")
    ax.set_ylabel("fraction of episodes unsolved")
    ax.set_ylim(0, 1.02)
    ax.set_title(title or "Unsolved fraction")
    ax.legend(fontsize=7, ncol=2)
    return _save(fig, path)


def oracle_eta_figure(
    distribution: pd.DataFrame, path: str | Path, title: str | None = None
) -> Path:
    """Oracle-eta distribution per stratum: left, the share of networks whose oracle eta is
    < 0 / = 0 / > 0 (stacked); right, the share at each eta level. ``distribution``:
    :func:`analysis.oracle_eta_distribution` rows of one condition."""
    strata = _present(distribution["stratum"])
    fig, (a1, a2) = plt.subplots(1, 2, figsize=(11, 4))
    x = np.arange(len(strata))
    bottom = np.zeros(len(strata))
    for name, mask, colour in (
        ("η < 0", lambda e: e < 0, "tab:blue"),
        ("η = 0", lambda e: e == 0, "tab:gray"),
        ("η > 0", lambda e: e > 0, "tab:pink"),
    ):
        d = distribution[mask(distribution["eta"])]
        frac = d.groupby(d["stratum"].astype(str))["fraction"].sum().reindex(strata)
        v = frac.fillna(0).to_numpy()
        a1.bar(x, v, bottom=bottom, color=colour, label=name)
        for xi, b, vi in zip(x, bottom, v, strict=True):
            if vi > 0.04:
                a1.text(xi, b + vi / 2, f"{100 * vi:.0f}%", ha="center", va="center", fontsize=8)
        bottom += v
    a1.set_xticks(x, [_label(s) for s in strata])
    a1.set_ylabel("fraction of networks")
    a1.set_title("oracle η sign")
    a1.legend(fontsize=8)
    levels = np.sort(distribution["eta"].unique())
    for s in strata:
        d = distribution[distribution["stratum"].astype(str) == s]
        f = d.groupby("eta")["fraction"].sum().reindex(levels).fillna(0)
        a2.plot(np.arange(len(levels)), f.to_numpy(), "o-", label=_label(s))
    a2.set_xticks(np.arange(len(levels)), [_level(v) for v in levels], rotation=60, fontsize=7)
    a2.set_xlabel("oracle η")
    a2.set_ylabel("fraction of networks")
    a2.set_title("oracle η level")
    a2.legend(fontsize=8)
    fig.suptitle(title or "Per-network oracle η")
    return _save(fig, path)


def dose_response_figure(gains: pd.DataFrame, path: str | Path, title: str | None = None) -> Path:
    """Mean per-network max phase-2 gain against the post-switch duration, one line per
    (variant, protocol, stratum). ``gains``: the first frame of
    :func:`analysis.dose_response`."""
    fig, ax = plt.subplots(figsize=(6, 4))
    fams = gains[["variant", "protocol"]].drop_duplicates().itertuples(index=False)
    for variant, protocol in fams:
        g = gains[(gains["variant"] == variant) & (gains["protocol"] == protocol)]
        for s in _present(g["stratum"]):
            c = g[g["stratum"].astype(str) == s].sort_values("duration")
            ax.plot(
                c["duration"], c["oracle_gain"], "o-", label=f"{variant} {protocol} {_label(s)}"
            )
    ax.axhline(0, color="black", lw=0.8)
    ax.set_xlabel("post-switch duration (steps)")
    ax.set_ylabel("mean max phase-2 Δr (η ≠ 0)")
    ax.set_title(title or "Dose-response")
    ax.legend(fontsize=7)
    return _save(fig, path)


def phase2_figure(points: pd.DataFrame, path: str | Path, title: str | None = None) -> Path:
    """Mean phase-2 Δr against η, one panel per stratum, one line per λ (the published
    F1 curves). ``points``: :func:`analysis.point_gains` rows of one non-stationary
    condition."""
    strata = _present(points["stratum"])
    fig, axes = plt.subplots(1, max(1, len(strata)), figsize=(3.6 * max(1, len(strata)), 3.6))
    axes = np.atleast_1d(axes)
    for ax, s in zip(axes, strata, strict=False):
        d = points[points["stratum"].astype(str) == s]
        for decay, g in d.groupby("decay"):
            g = g.sort_values("eta")
            ax.plot(g["eta"], g["mean_gain_phase2"], "o-", ms=4, label=f"λ = {_level(decay)}")
        ax.axhline(0, color="black", lw=0.6, ls="--")
        ax.axvline(0, color="grey", lw=0.4)
        ax.set_xlabel("η")
        ax.set_title(_label(s))
        ax.legend(fontsize=7)
    axes[0].set_ylabel("mean phase-2 Δr")
    fig.suptitle(title or "Phase-2 Δr after the switch")
    return _save(fig, path)


def transitions_figure(table: pd.DataFrame, path: str | Path, title: str | None = None) -> Path:
    """The stratum transition matrices (fractions of the From row) side by side, one per
    kind (oracle, best fixed). ``table``: :func:`analysis.transitions` rows of one
    condition."""
    kinds = list(dict.fromkeys(table["kind"]))
    fig, axes = plt.subplots(1, len(kinds), figsize=(4.6 * len(kinds), 4.2))
    axes = np.atleast_1d(axes)
    for ax, kind in zip(axes, kinds, strict=True):
        t = table[table["kind"] == kind]
        m = t.pivot(index="from_stratum", columns="to_stratum", values="fraction")
        c = t.pivot(index="from_stratum", columns="to_stratum", values="count")
        m, c = m.reindex(index=STRATA, columns=STRATA), c.reindex(index=STRATA, columns=STRATA)
        ax.imshow(m.to_numpy(np.float64), cmap="Blues", vmin=0, vmax=1)
        for i in range(len(STRATA)):
            for j in range(len(STRATA)):
                f, n = m.iloc[i, j], c.iloc[i, j]
                if n:
                    ax.text(
                        j,
                        i,
                        f"{f:.2f}\n({int(n)})",
                        ha="center",
                        va="center",
                        fontsize=7,
                        color="white" if f > 0.6 else "black",
                    )
        ax.set_xticks(range(len(STRATA)), [_label(s) for s in STRATA], rotation=45, fontsize=8)
        ax.set_yticks(range(len(STRATA)), [_label(s) for s in STRATA], fontsize=8)
        ax.set_xlabel("To (baseline + Δr)")
        ax.set_ylabel("From (baseline, sweep seeds)")
        ax.set_title(kind.replace("_", " "))
    fig.suptitle(title or "Stratum transitions (η ≠ 0)")
    return _save(fig, path)


def summary_figure(table: pd.DataFrame, path: str | Path, title: str | None = None) -> Path:
    """Per stratum: (a) best fixed and oracle mean Δr with their 95% bootstrap CIs, (b) %
    of networks improved by the oracle, (c) harm and severe-harm rates, (d) ceiling-
    corrected capture. ``table``: :func:`analysis.stratum_table` rows of one condition."""
    strata = _present(table["stratum"])
    t = table.assign(stratum=table["stratum"].astype(str)).set_index("stratum").loc[strata]
    x = np.arange(len(strata))
    labels = [_label(s) for s in strata]
    fig, axes = plt.subplots(1, 4, figsize=(16, 3.8))

    def bars(ax, cols, names, colours, scale=1.0, err=None):
        width = 0.8 / len(cols)
        for k, (col, name, colour) in enumerate(zip(cols, names, colours, strict=True)):
            v = scale * t[col].to_numpy(np.float64)
            xs = x - 0.4 + width * (k + 0.5)
            yerr = None
            if err is not None and err[k] is not None:
                lo, hi = (scale * t[c].to_numpy(np.float64) for c in err[k])
                yerr = np.nan_to_num(np.abs([v - lo, hi - v]))
            ax.bar(xs, np.nan_to_num(v), width, color=colour, label=name, yerr=yerr, capsize=3)
        ax.set_xticks(x, labels, rotation=20, fontsize=8)
        ax.legend(fontsize=7)

    bars(
        axes[0],
        ["best_fixed_gain", "oracle_gain"],
        ["best fixed", "oracle"],
        ["tab:blue", "tab:red"],
        err=[("fixed_ci_low", "fixed_ci_high"), ("oracle_ci_low", "oracle_ci_high")],
    )
    axes[0].axhline(0, color="black", lw=0.6)
    axes[0].set_ylabel("mean Δr")
    axes[0].set_title("(a) oracle and best fixed Δr (95% CI)")
    bars(axes[1], ["frac_improved"], ["oracle > 0"], ["tab:red"], 100.0)
    axes[1].set_ylabel("% of networks")
    axes[1].set_title("(b) improved by the oracle")
    bars(
        axes[2],
        ["harm_rate", "severe_harm_rate"],
        ["Δ fitness < -0.01", "< -0.05"],
        ["tab:orange", "tab:brown"],
        100.0,
    )
    axes[2].set_ylabel("% of η ≠ 0 rows")
    axes[2].set_title("(c) harm")
    bars(axes[3], ["capture"], ["capture"], ["tab:green"], 100.0)
    axes[3].set_ylabel("% of own headroom")
    axes[3].set_title("(d) ceiling-corrected capture")
    fig.suptitle(title or "Per-stratum summary")
    return _save(fig, path)


def retention_figure(table: pd.DataFrame, path: str | Path, title: str | None = None) -> Path:
    """OFF->ON retention: per (variant, switch step) and stratum, the always-on and the
    OFF->ON phase-2 oracle means, the retention printed above. ``table``:
    :func:`analysis.off_on_retention`."""
    groups = list(dict.fromkeys(zip(table["variant"], table["switch_step"], strict=True)))
    fig, axes = plt.subplots(1, len(groups), figsize=(5.5 * len(groups), 4), squeeze=False)
    for ax, (variant, switch) in zip(axes[0], groups, strict=True):
        t = table[(table["variant"] == variant) & (table["switch_step"] == switch)]
        strata = _present(t["stratum"])
        t = t.assign(stratum=t["stratum"].astype(str)).set_index("stratum").loc[strata]
        x = np.arange(len(strata))
        al, oo = t["always_oracle"].to_numpy(float), t["off_on_oracle"].to_numpy(float)
        ax.bar(x - 0.2, np.nan_to_num(al), 0.4, label="always on", color="tab:blue")
        ax.bar(x + 0.2, np.nan_to_num(oo), 0.4, label="OFF→ON", color="tab:orange")
        for xi, top, r in zip(x, np.fmax(al, oo), t["retention"].to_numpy(float), strict=True):
            if np.isfinite(r):
                ax.text(xi, np.nan_to_num(top), f"{100 * r:.0f}%", ha="center", va="bottom")
        ax.axhline(0, color="black", lw=0.6)
        ax.set_xticks(x, [_label(s) for s in strata], rotation=20, fontsize=8)
        ax.set_ylabel("mean max phase-2 Δr")
        ax.set_title(f"{variant}, switch {switch:g}")
        ax.legend(fontsize=7)
        ax.margins(y=0.15)
    fig.suptitle(title or "OFF→ON retention")
    return _save(fig, path)
