"""The driver: :func:`analyze` computes every statistic of one or more sweeps, writes the
CSV tables, the Markdown report (:func:`markdown_table`) and the figures
(:mod:`runs.analysis.figures`), and returns the headline metrics."""

from __future__ import annotations

import math
import re
from collections.abc import Iterable, Mapping
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from ...envs.tasks import STRATA, task_spec
from . import nonstationary as NS
from .across_sweeps import (
    adaptation_premium,
    always_on_oracle,
    competence_rates,
    dose_response,
    off_on_retention,
    unsolved_fraction,
    weight_change_ratio,
)
from .per_network import network_table
from .per_stratum import oracle_eta_distribution, point_gains, stratum_table, transitions
from .preparing import condition_label, prepare

# --------------------------------------------------------------------------- the driver

ROLES = ("static", "nonstationary", "off_on", "always", "dose_response", "unsolved")
# per task: reward ceiling and floor of the capture (STATISTICS.md 5), the top stratum's
# lower bound, the harm normaliser (delta fitness = delta reward / scale)
TASK_STATS = {
    "cartpole": {"ceiling": 500.0, "floor": 8.0, "top": 475.0, "scale": 500.0},
    "acrobot": {"ceiling": -75.0, "floor": -500.0, "top": -100.0, "scale": 500.0},
}
HEADLINE = (
    "n_networks",
    "oracle_gain",
    "frac_improved",
    "oracle_ci_low",
    "oracle_ci_high",
    "best_fixed_gain",
    "regret",
    "cv_transfer",
    "cv_noise",
    "harm_rate",
    "severe_harm_rate",
    "normalised_harm",
    "cohens_d",
    "welch_p",
    "d_ci_low",
    "d_ci_high",
    "eps2_eta",
    "eps2_decay",
    "capture",
    "frac_oracle_eta_neg",
    "frac_oracle_eta_zero",
    "frac_oracle_eta_pos",
)
# the non-stationary tables: (table name, columns logged as metrics)
NS_METRICS = {
    "disruption": ("phase1_mean", "phase2_mean", "phase1_share", "phase2_share",
                   "survival_rate", "phase2_std"),
    "plasticity_activity": ("dw_phase1_mean", "dw_phase2_mean", "phase1_active",
                            "phase2_active"),
    "phase2_helped": ("helped", "frac_helped", "mean_delta", "median_delta"),
    "dw_vs_improvement": ("spearman_rho", "p_value"),
    "phase1_cost": ("best_eta", "phase1_cost", "phase2_gain", "net_total"),
    "always_on_oracle": ("always_oracle",),
}  # fmt: skip
NOTES = """## Notes: how the published numbers were computed

These tables follow `STATISTICS.md` (the rules re-derived from the authors' published
files); where the published rule is odd, it was used anyway:

- **Ties**: every per-network arg-max takes the *first maximal row in the sweep file's
  order* (pandas `idxmax`), not the grid order; sorting the rows changes published numbers
  (the heavy-pole Low-mid dw/improvement rho goes from -0.051 to +0.491). Per-stratum cells
  (best fixed point, best eta, worst cell) tie to the first in ascending (eta, lambda).
- **Oracle** O(n) includes the eta = 0 points (O >= 0). Oracle eta sign (T18): a network
  whose maximum an eta = 0 point attains counts as eta = 0, not as anti-Hebbian; the
  file-order counts are the random-RNN rule (T4a), the "improved only" counts the Acrobot
  rule. Regret is "---" when the mean oracle gain is <= 0.
- **Cohen's d** is over ROWS (network x point, eta = 0 dropped), pooled sample SD, 0 when
  that SD is 0; p is a Welch t-test on the same rows; the 95% CI resamples the
  anti-Hebbian and the Hebbian rows independently (networks ignored), as published. The
  network-cluster bootstrap CI is an extra column, more defensible (rows of one network
  are not independent) but not the paper's; it is wider.
- **Harm**: a row harms when delta fitness = delta reward / 500 < -0.01 (severe < -0.05),
  eta != 0 rows; "normalised harm" is the worst eta != 0 cell's mean delta fitness.
- **Capture** is the mean over networks of each network's gain / its own headroom (no
  gain and no headroom count as 0), not mean gain / mean headroom.
- **Population SDs** (ddof 0): the disruption phase-2 SD, the premium SD and the
  co-evolution Cohen's d, as published. Oracle / fixed 95% CIs: `default_rng(42)` per
  stratum, 10,000 `choice` resamples of the best cell's rows, then of the per-network O.
- **Adaptation premium**: the non-stationary oracle over every point of its grid minus
  the static oracle over every point of the static sweep (the full extended grid in the
  paper), not restricted to shared points; Wilcoxon (scipy defaults) only with n >= 10.
- **OFF->ON retention** uses phase-2 gains: OFF->ON oracle over eta != 0, always-on
  oracle over every point but (0, 0). **Dose-response** rho is against the post-switch
  duration (max_steps - switch step) with the one-sided exact permutation p (n = 4: the
  t-approximation is degenerate).
- **Stratum transitions**: eta != 0 rows; From is the stratum of the row's own baseline
  on the sweep's seeds (networks regroup), To that of baseline + gain.
- **Kruskal-Wallis** epsilon^2 = H / (N - 1) over eta != 0 rows (not pinned by a
  published file). **Split-half CV** ("advantage kept") is the project's rule (the
  published script is unknown): odd episodes choose, even ones score, over networks with
  O(n) > 0; unavailable on imported sweeps, which have per-row means only.
"""


def _names(value: str | Iterable[str] | None) -> list[str]:
    if value is None:
        return []
    return [value] if isinstance(value, str) else list(value)


def _key(*parts: Any) -> str:
    """An MLflow-safe metric name."""
    return ".".join(re.sub(r"[^\w\-]+", "_", str(p)) for p in parts if p not in (None, ""))


def _slug(*parts: Any) -> str:
    """A file-name-safe tag."""
    return "_".join(re.sub(r"[^\w\-]+", "_", str(p)) for p in parts if p not in (None, ""))


def _fmt(v: Any, kind: str = "g") -> str:
    if v is None or v is pd.NA or (isinstance(v, float | np.floating) and math.isnan(v)):
        return "---"
    if isinstance(v, bool | np.bool_):
        return "yes" if v else "no"
    if isinstance(v, int | np.integer):
        return f"{int(v):,}"
    if isinstance(v, float | np.floating):
        if not math.isfinite(v):
            return str(float(v))
        if kind == "%":
            return f"{100 * v:.1f}%"
        if kind == "+":
            return f"{v:+.1f}"
        if kind == "p":
            return f"{v:.2e}" if v < 1e-3 else f"{v:.3f}"
        if kind == "d":
            return f"{v:+.2f}"
        if kind == "3":
            return f"{v:+.3f}"
        if kind == "2":
            return f"{v:.2f}"
        if kind == "+2":
            return f"{v:+.2f}"
        if kind == "+3":
            return f"{v:+.3f}"
        if kind == "e":
            return f"{v:.3e}"
        return f"{v:.4g}"
    return str(v)


def markdown_table(table: pd.DataFrame, columns: Mapping[str, tuple[str, str]]) -> str:
    """A Markdown table of ``table``: ``columns`` maps a column to (header, format) with
    format one of ``g`` (general), ``%`` (fraction as percent), ``+`` (signed, 1 decimal),
    ``d`` / ``3`` (signed, 2 / 3 decimals), ``+2`` / ``+3`` (the same), ``2`` (2
    decimals), ``e`` (scientific), ``p`` (p-value). NaN cells print ``---``."""
    cols = [c for c in columns if c in table.columns]
    lines = [
        "| " + " | ".join(columns[c][0] for c in cols) + " |",
        "|" + "|".join("---" for _ in cols) + "|",
    ]
    for rec in table[cols].itertuples(index=False):
        lines.append(
            "| " + " | ".join(_fmt(v, columns[c][1]) for c, v in zip(cols, rec, strict=True)) + " |"
        )
    return "\n".join(lines)


C = {"condition": ("Condition", "g"), "stratum": ("Stratum", "g")}
STRATUM_COLUMNS = {
    **C,
    "n_networks": ("N", "g"),
    "baseline_mean": ("Baseline", "g"),
    "oracle_gain": ("Oracle Δr", "+"),
    "oracle_ci_low": ("CI low", "+"),
    "oracle_ci_high": ("CI high", "+"),
    "frac_improved": ("% Impr.", "%"),
    "best_fixed_eta": ("Best η", "g"),
    "best_fixed_decay": ("Best λ", "g"),
    "best_fixed_gain": ("Fixed Δr", "+"),
    "fixed_ci_low": ("CI low", "+"),
    "fixed_ci_high": ("CI high", "+"),
    "regret": ("Regret", "%"),
}
CV_COLUMNS = {
    **C,
    "cv_n_networks": ("N (O > 0)", "g"),
    "cv_transfer": ("Advantage kept", "%"),
    "cv_noise": ("Noise", "%"),
    "cv_oracle_gain": ("CV oracle Δr", "+"),
    "cv_fixed_eta": ("CV fixed η", "g"),
    "cv_fixed_decay": ("CV fixed λ", "g"),
    "cv_fixed_gain": ("CV fixed Δr", "+"),
    "cv_regret": ("CV regret", "%"),
    "cv_advantage_share": ("Advantage share (project)", "%"),
}
HARM_COLUMNS = {
    **C,
    "n_plastic_pairs": ("Plastic rows", "g"),
    "harm_rate": ("Harm rate", "%"),
    "severe_harm_rate": ("Severe", "%"),
    "worst_eta": ("Worst η", "g"),
    "worst_decay": ("Worst λ", "g"),
    "worst_gain": ("Worst Δr", "+"),
    "normalised_harm": ("Normalised harm", "3"),
}
CAPTURE_COLUMNS = {
    **C,
    "capture": ("Capture", "%"),
    "mean_headroom": ("Mean headroom", "+"),
}
D_COLUMNS = {
    **C,
    "n_anti": ("Anti rows", "g"),
    "n_hebb": ("Hebb rows", "g"),
    "cohens_d": ("d", "3"),
    "d_ci_low": ("CI low", "d"),
    "d_ci_high": ("CI high", "d"),
    "welch_p": ("Welch p", "p"),
    "d_ci_low_networks": ("CI low (networks)", "d"),
    "d_ci_high_networks": ("CI high (networks)", "d"),
    "eps2_eta": ("ε² η", "%"),
    "kw_eta_p": ("p η", "p"),
    "eps2_decay": ("ε² λ", "%"),
    "kw_decay_p": ("p λ", "p"),
}
ETA_COLUMNS = {
    **C,
    "frac_oracle_eta_neg": ("Oracle η<0", "%"),
    "frac_oracle_eta_zero": ("η=0", "%"),
    "frac_oracle_eta_pos": ("η>0", "%"),
    "n_improved": ("Improved", "g"),
    "n_oracle_eta_neg_improved": ("η<0 (impr.)", "g"),
    "n_oracle_eta_pos_improved": ("η>0 (impr.)", "g"),
    "n_oracle_eta_neg_file": ("η<0 (file order)", "g"),
    "n_oracle_eta_zero_file": ("η=0 (file order)", "g"),
    "n_oracle_eta_pos_file": ("η>0 (file order)", "g"),
}
DISRUPTION_COLUMNS = {
    **C,
    "n_networks": ("N", "g"),
    "phase1_mean": ("Phase-1 reward", "2"),
    "phase2_mean": ("Phase-2 reward", "2"),
    "phase1_share": ("Phase 1 of max", "%"),
    "phase2_share": ("Phase 2 of max", "%"),
    "survival_rate": ("Survive switch", "%"),
    "phase2_std": ("Phase-2 SD (pop.)", "2"),
}
BEST_ETA_COLUMNS = {
    **C,
    "decay": ("λ", "g"),
    "best_eta": ("Best η", "g"),
    "gain_phase2": ("Phase-2 Δr", "+2"),
    "gain_total": ("Total Δr", "+2"),
    "dw_phase2": ("Phase-2 |Δw|", "e"),
    "n_per_eta": ("N per η", "g"),
}
ACTIVITY_COLUMNS = {
    **C,
    "n": ("Rows", "g"),
    "dw_phase1_mean": ("Phase-1 |Δw|", "e"),
    "dw_phase2_mean": ("Phase-2 |Δw|", "e"),
    "phase1_active": ("Phase 1 active", "%"),
    "phase2_active": ("Phase 2 active", "%"),
}
HELPED_COLUMNS = {
    **C,
    "n": ("N", "g"),
    "helped": ("Helped", "g"),
    "frac_helped": ("% helped", "%"),
    "mean_delta": ("Mean max phase-2 Δr", "+2"),
    "median_delta": ("Median", "+2"),
    "spearman_rho": ("ρ(|Δw|, Δr)", "3"),
    "p_value": ("p", "p"),
}
COST_COLUMNS = {
    **C,
    "best_eta": ("Best η", "g"),
    "phase1_cost": ("Phase-1 Δr", "+2"),
    "phase2_gain": ("Phase-2 Δr", "+2"),
    "net_total": ("Net", "+2"),
    "n_per_eta": ("N per η", "g"),
    "always_oracle": ("Always-on oracle (phase 2)", "+3"),
}
PREMIUM_COLUMNS = {
    **C,
    "n_matched": ("N", "g"),
    "nonstat_oracle_mean": ("NS oracle Δr", "+2"),
    "static_oracle_mean": ("Static oracle Δr", "+2"),
    "premium_mean": ("Premium", "+2"),
    "premium_median": ("Median", "+2"),
    "premium_std": ("SD (pop.)", "2"),
    "frac_premium_positive": ("% positive", "%"),
    "ttest_t": ("t", "3"),
    "ttest_p": ("t p", "p"),
    "wilcoxon_p": ("Wilcoxon p", "p"),
}
RETENTION_COLUMNS = {
    "variant": ("Variant", "g"),
    "switch_step": ("Switch", "g"),
    "stratum": ("Stratum", "g"),
    "n_networks": ("N", "g"),
    "off_on_oracle": ("OFF→ON oracle (phase 2)", "+3"),
    "always_oracle": ("Always-on oracle (phase 2)", "+3"),
    "retention": ("Retention", "%"),
    "frac_off_on_positive": ("OFF→ON > 0", "%"),
    "frac_always_positive": ("Always-on > 0", "%"),
}


def _resolve_roles(
    roles: Mapping[str, Any] | None,
    sweeps: Mapping[str, Any],
    prepared: Mapping[str, pd.DataFrame],
    ceiling: float,
) -> dict[str, list]:
    roles = dict(roles or {})
    unknown = set(roles) - set(ROLES)
    if unknown:
        raise ValueError(f"unknown role(s) {sorted(unknown)}; roles are {ROLES}")
    out = {r: _names(roles.get(r)) for r in ROLES}
    for role, names in out.items():
        bad = [n for n in names if n not in sweeps]
        if bad:
            raise ValueError(f"role {role!r} names unknown sweep(s) {bad}")
    if "dose_response" not in roles:
        out["dose_response"] = [
            name
            for name, p in prepared.items()
            if (
                p.groupby(["variant", "protocol"], observed=True)["switch_step"].nunique() > 1
            ).any()
        ]
    if "unsolved" not in roles and ceiling <= 0:
        out["unsolved"] = [
            n
            for n, f in sweeps.items()
            if "lengths" in f.columns and "baseline_lengths" in f.columns
        ]
    if len(out["static"]) > 1:
        raise ValueError("role 'static' takes one sweep")
    return out


def _split_pools(pools: Mapping[str, pd.DataFrame]) -> tuple[pd.DataFrame, pd.DataFrame]:
    if "developmental" in pools and "random" in pools:
        return pools["developmental"], pools["random"]
    if len(pools) == 1:
        (pool,) = pools.values()
        src = pool["source"].astype(object)
        return pool[src != "random"], pool[src == "random"]
    raise ValueError(
        "pools: give {'developmental': df, 'random': df} or one frame whose "
        "'source' column tells them apart"
    )


def transition_markdown(table: pd.DataFrame) -> str:
    """The transition matrices of :func:`transitions` (one condition and kind) as a
    Markdown table: rows From, columns To, cells ``count (fraction)``."""
    t = table.set_index(["from_stratum", "to_stratum"])
    lines = [
        "| From \\ To | " + " | ".join(STRATA) + " | N |",
        "|" + "|".join("---" for _ in range(len(STRATA) + 2)) + "|",
    ]
    for f in STRATA:
        cells = []
        for to in STRATA:
            c, fr = t.loc[(f, to), "count"], t.loc[(f, to), "fraction"]
            cells.append(f"{int(c):,} ({fr:.3f})" if c else "0")
        total = int(t.loc[f, "count"].sum())
        lines.append(f"| {f} | " + " | ".join(cells) + f" | {total:,} |")
    return "\n".join(lines)


def _task_stats(task, ceiling, floor, top_threshold, scale, strata_bounds):
    name = task or ("acrobot" if ceiling is not None and ceiling <= 0 else "cartpole")
    base = TASK_STATS.get(name, TASK_STATS["cartpole"])
    bounds = strata_bounds
    if bounds is None:
        try:
            bounds = task_spec(name).strata_bounds
        except ValueError:
            bounds = task_spec("cartpole").strata_bounds
    if ceiling is not None and task is None and ceiling == 0.0 and name == "acrobot":
        ceiling = None  # the old Acrobot convention (ceiling 0): the published -75 instead
    return {
        "task": name,
        "ceiling": base["ceiling"] if ceiling is None else float(ceiling),
        "floor": base["floor"] if floor is None else float(floor),
        "top": base["top"] if top_threshold is None else float(top_threshold),
        "scale": base["scale"] if scale is None else float(scale),
        "bounds": tuple(float(b) for b in bounds),
    }


def analyze(
    sweeps: Mapping[str, pd.DataFrame],
    out_dir: str | Path,
    pools: Mapping[str, pd.DataFrame] | None = None,
    roles: Mapping[str, str | Iterable[str]] | None = None,
    ceiling: float | None = None,
    top_threshold: float | None = None,
    scale: float | None = None,
    max_steps: int = 500,
    n_boot: int = 10_000,
    seed: int = 0,
    figures: bool = True,
    *,
    task: str | None = None,
    floor: float | None = None,
    strata_bounds: tuple[float, ...] | None = None,
    ns_decay: float = NS.NS_DECAY,
    oracle_boot: int | None = None,
    d_max_rows: int = 60_000,
    sources: Mapping[str, str] | None = None,
) -> dict[str, float]:
    """Compute every statistic, write ``tables/*.csv``, ``report.md`` and ``figures/*.png``
    under ``out_dir``, and return the headline metrics as a flat {name: float} dict.

    ``sweeps`` maps a sweep name to its frame (raw or prepared; raw is needed for the
    unsolved-fraction curves). Per sweep, whatever the roles: the per-(condition, stratum)
    statistics of :func:`stratum_table` (STATISTICS.md 1-7, 9), the stratum transition
    matrices (8), the per-point gains, the oracle point per network and the oracle-eta
    distribution, and for every condition with a switch step the non-stationary tables of
    :mod:`runs.analysis.nonstationary` (10) and the always-on oracle of the OFF->ON
    retention (11); figures: one heatmap per condition and stratum, Cohen's d, oracle eta,
    transitions, and the phase-2 curves of a non-stationary condition.

    ``roles`` (all optional; a value is a sweep name or a list of names) enables the
    cross-sweep statistics:

    * ``static`` (one sweep) with ``nonstationary`` (one or more; each condition, i.e.
      variant / switch step, separately): the adaptation premium (full grids), and the
      phase-2 / phase-1 weight-change ratio of the non-stationary sweeps;
    * ``off_on`` with ``always``: OFF->ON retention, paired by (variant, switch step);
    * ``dose_response``: default every sweep with several switch steps for one (variant,
      protocol);
    * ``unsolved``: the sweeps whose unsolved-fraction curves are drawn; default every raw
      sweep with episode lengths when the task is Acrobot, else none.

    ``pools``: ``{"developmental": pool, "random": pool}`` (or one pool frame holding both
    sources, told apart by ``source == "random"``) for the competence rates (over the
    valid networks of each).

    ``task`` (``cartpole`` default, or ``acrobot``) sets the capture ceiling / floor
    (500 / 8; Acrobot -75 / -500), the strata bounds of the transitions and the harm
    scale (500); ``ceiling``, ``floor``, ``top_threshold``, ``scale``, ``strata_bounds``
    override them. ``max_steps``: episode cap (phase-2 length, dose-response duration,
    unsolved curves). ``n_boot`` / ``seed``: Cohen's d bootstraps (``d_max_rows``: larger
    groups get no row bootstrap); ``oracle_boot`` (default ``n_boot``): the oracle / fixed
    CIs (seed 42). ``ns_decay``: the lambda of the non-stationary per-network tables
    (0.01). ``sources``: ``{sweep: description}`` printed in the report (an imported file).

    Metric names: ``<sweep>.<condition>.<stratum>.<statistic>`` (the condition is left out
    for a single-condition sweep) for the :data:`HEADLINE` statistics, the transitions
    (``transition_<kind>_to_<stratum>``, the From stratum in the name's stratum place) and
    the non-stationary tables (``<table>.<column>``, e.g.
    ``B0_6_heavy_pole.high_mid.disruption.phase2_share``);
    ``premium.<condition>.<stratum>.{premium_mean,ttest_p,wilcoxon_p}``,
    ``dw_ratio.<sweep>.<condition>.<stratum>``,
    ``retention.<variant>_s<switch>.<stratum>.{retention,off_on_oracle,always_oracle}``,
    ``dose.<sweep>.<variant>[.off_on].<stratum>.{rho,p_exact}`` and
    ``competence.{developmental,random,ratio}``. Non-finite values are left out.
    """
    from . import figures as F

    ts = _task_stats(task, ceiling, floor, top_threshold, scale, strata_bounds)
    out = Path(out_dir)
    tables_dir, fig_dir = out / "tables", out / "figures"
    tables_dir.mkdir(parents=True, exist_ok=True)
    if figures:
        fig_dir.mkdir(parents=True, exist_ok=True)
    if not sweeps:
        raise ValueError("analyze needs at least one sweep")
    prepared = {name: prepare(f) for name, f in sweeps.items()}
    role = _resolve_roles(roles, sweeps, prepared, -1.0 if ts["task"] == "acrobot" else 1.0)
    metrics: dict[str, float] = {}
    report = ["# Plasticity sweep analysis", ""]
    collected: dict[str, list[pd.DataFrame]] = {}
    fig_paths: list[Path] = []

    def put(name, value):
        try:
            v = float(value)
        except (TypeError, ValueError):
            return
        if math.isfinite(v):
            metrics[name] = v

    def keep(table_name, sweep, table):
        collected.setdefault(table_name, []).append(
            table.assign(sweep=sweep)[["sweep", *table.columns]] if sweep is not None else table
        )

    def link(path):
        fig_paths.append(path)
        return f"![{path.stem}](figures/{path.name})"

    for name, p in prepared.items():
        nets = network_table(p)
        pts = point_gains(p, ts["scale"])
        st = stratum_table(
            p, ts["ceiling"], ts["top"], ts["scale"], n_boot, seed, nets, pts,
            floor=ts["floor"], oracle_boot=oracle_boot, d_max_rows=d_max_rows,
        )  # fmt: skip
        dist = oracle_eta_distribution(p, nets)
        trans = transitions(p, ts["bounds"], nets, pts)
        keep("strata", name, st)
        keep("points", name, pts)
        keep("oracle_eta", name, dist)
        keep("network_oracle", name, nets)
        keep("transitions", name, trans)
        conds = list(st["condition"].astype(str).unique())
        multi = len(conds) > 1
        # the paper's "---": no fixed plastic setting helps (frozen point best, or gain <= 0)
        shown = st.copy()
        frozen = ~shown["best_fixed_plastic"].astype(bool) | (shown["best_fixed_gain"] <= 0)
        shown.loc[frozen, ["best_fixed_eta", "best_fixed_decay"]] = np.nan
        for rec in st.to_dict("records"):
            cond = rec["condition"] if multi else None
            for col in HEADLINE:
                put(_key(name, cond, rec["stratum"], col), rec.get(col))
        for rec in trans[trans["count"] > 0].to_dict("records"):
            cond = rec["condition"] if multi else None
            put(
                _key(
                    name,
                    cond,
                    rec["from_stratum"],
                    f"transition_{rec['kind']}_to_{rec['to_stratum']}",
                ),
                rec["fraction"],
            )
        per_episode = bool(p["per_episode"].all()) if len(p) else True
        report += [
            f"## Sweep `{name}`",
            "",
            f"{nets['network_id'].nunique():,} networks, {len(p):,} rows, "
            f"{pts[['eta', 'decay']].drop_duplicates().shape[0]} grid points, "
            f"conditions: {', '.join(conds)}.",
            "",
        ]
        if sources and name in sources:
            report += [f"Imported from {sources[name]}.", ""]
        if not per_episode:
            report += [
                "Per-row means only (an imported published sweep): the split-half "
                "cross-validation, the unsolved-fraction curves and the per-episode "
                "weight-change ratio are unavailable for it.",
                "",
            ]
        report += [
            "### Oracle gain, % improved, best fixed point and regret",
            "",
            "95% CIs: percentile bootstrap (STATISTICS.md 1). Regret = 1 - fixed / oracle.",
            "",
            markdown_table(shown, STRATUM_COLUMNS),
            "",
            "### Split-half cross-validation (advantage kept)",
            "",
        ]
        if per_episode:
            report += [
                "Odd episodes choose each network's point, even episodes score it; over the "
                "networks with oracle gain > 0 (project rule: the published script is "
                "unknown).",
                "",
                markdown_table(st, CV_COLUMNS),
                "",
            ]
        else:
            report += ["Unavailable: the sweep has no per-episode rewards.", ""]
        report += [
            "### Harm (η ≠ 0 rows; Δ fitness < -0.01, severe < -0.05)",
            "",
            markdown_table(st, HARM_COLUMNS),
            "",
            "### Ceiling-corrected capture (mean of each network's gain / own headroom)",
            "",
            markdown_table(st, CAPTURE_COLUMNS),
            "",
            "### Anti-Hebbian vs Hebbian (Cohen's d over rows, Welch p) and Kruskal-Wallis ε²",
            "",
            markdown_table(st, D_COLUMNS),
            "",
            "### Oracle η sign",
            "",
            "T18 rule (η = 0 wins ties at the maximum); improved-only counts (O > 0); "
            "file-order counts (the first maximal row, the random-RNN rule).",
            "",
            markdown_table(st, ETA_COLUMNS),
            "",
            "### Stratum transitions (η ≠ 0; From = baseline on the sweep's seeds)",
            "",
        ]
        for cond in conds:
            for kind in ("oracle", "best_fixed"):
                sub = trans[(trans["condition"] == cond) & (trans["kind"] == kind)]
                if sub["count"].sum() == 0:
                    continue
                what = {
                    "oracle": "per-network η ≠ 0 oracle",
                    "best_fixed": "best fixed η ≠ 0 cell per stratum",
                }[kind]
                report += [
                    f"{cond}, {what}:",
                    "",
                    transition_markdown(sub),
                    "",
                ]
        # ---- non-stationary conditions (switch step): STATISTICS.md 10, 11
        if p["switch_step"].notna().any():
            ns_nets = NS.phase2_networks(p, ns_decay)
            ns_tables = {
                "disruption": NS.disruption(p, max_steps),
                "best_eta": NS.best_eta(p),
                "plasticity_activity": NS.plasticity_activity(p, ns_decay),
                "phase2_helped": NS.phase2_helped(p, ns_decay, ns_nets),
                "dw_vs_improvement": NS.dw_vs_improvement(p, ns_decay, ns_nets),
                "phase1_cost": NS.phase1_cost(p, ns_decay),
                "always_on_oracle": always_on_oracle(p),
            }
            for tname, tab in ns_tables.items():
                keep(tname, name, tab)
                for rec in tab.to_dict("records"):
                    cond = rec["condition"] if multi else None
                    if tname == "best_eta":
                        for col in ("best_eta", "gain_phase2", "gain_total", "dw_phase2"):
                            put(
                                _key(name, cond, rec["stratum"], tname, f"d{rec['decay']:g}", col),
                                rec[col],
                            )
                        continue
                    for col in NS_METRICS[tname]:
                        put(_key(name, cond, rec["stratum"], tname, col), rec.get(col))
            keep("phase2_networks", name, ns_nets)
            helped = ns_tables["phase2_helped"].merge(
                ns_tables["dw_vs_improvement"].drop(columns="n"),
                on=["condition", "stratum"],
                how="left",
            )
            overall = NS.overall_helped(ns_tables["phase2_helped"])
            cost = ns_tables["phase1_cost"].merge(
                ns_tables["always_on_oracle"].drop(columns="n_networks"),
                on=["condition", "stratum"],
                how="outer",
            )
            report += [
                "### Non-stationary: disruption of the frozen networks (η = 0 rows)",
                "",
                markdown_table(ns_tables["disruption"], DISRUPTION_COLUMNS),
                "",
                "### Non-stationary: best η per λ (cell means over networks, by phase-2 Δr)",
                "",
                markdown_table(ns_tables["best_eta"], BEST_ETA_COLUMNS),
                "",
                f"### Non-stationary: plasticity activity (η ≠ 0, λ = {ns_decay:g})",
                "",
                markdown_table(ns_tables["plasticity_activity"], ACTIVITY_COLUMNS),
                "",
                f"### Non-stationary: phase-2 % helped (per network, η ≠ 0, λ = {ns_decay:g}) "
                "and Spearman ρ of |Δw| vs phase-2 Δr",
                "",
                markdown_table(helped, HELPED_COLUMNS),
                "",
                "Overall: "
                + "; ".join(
                    f"{r.condition} {int(r.helped):,}/{int(r.n):,} helped"
                    for r in overall.itertuples()
                )
                + ".",
                "",
                f"### Non-stationary: phase-1 cost (λ = {ns_decay:g}) and the always-on oracle "
                "(every point but (0, 0), the OFF→ON retention denominator)",
                "",
                markdown_table(cost, COST_COLUMNS),
                "",
            ]
        if figures:
            for cond in conds:
                tag = _slug(name, cond if multi else None)
                sub_pts = pts[pts["condition"] == cond]
                sub_st = st[st["condition"] == cond]
                for stratum in sub_pts["stratum"].astype(str).unique():
                    path = F.heatmap_figure(
                        sub_pts,
                        stratum,
                        fig_dir / f"heatmap_{tag}_{stratum}.png",
                        title=f"{name} {cond}: {stratum} mean Δr",
                    )
                    report.append(link(path))
                report.append(
                    link(F.summary_figure(sub_st, fig_dir / f"summary_{tag}.png", f"{name} {cond}"))
                )
                report.append(
                    link(
                        F.cohens_d_figure(
                            sub_st, fig_dir / f"cohens_d_{tag}.png", title=f"{name} {cond}"
                        )
                    )
                )
                report.append(
                    link(
                        F.oracle_eta_figure(
                            dist[dist["condition"] == cond],
                            fig_dir / f"oracle_eta_{tag}.png",
                            title=f"{name} {cond}",
                        )
                    )
                )
                sub_tr = trans[trans["condition"] == cond]
                if sub_tr["count"].sum() > 0:
                    report.append(
                        link(
                            F.transitions_figure(
                                sub_tr, fig_dir / f"transitions_{tag}.png", title=f"{name} {cond}"
                            )
                        )
                    )
                if cond != "static" and sub_pts["mean_gain_phase2"].notna().any():
                    report.append(
                        link(
                            F.phase2_figure(
                                sub_pts, fig_dir / f"phase2_{tag}.png", title=f"{name} {cond}"
                            )
                        )
                    )
            report.append("")

    # ---- cross-sweep statistics
    if role["static"] and role["nonstationary"]:
        static = prepared[role["static"][0]]
        ns = pd.concat([prepared[n] for n in role["nonstationary"]], ignore_index=True)
        per_net, prem = adaptation_premium(ns, static)
        keep("adaptation_premium", None, prem)
        keep("adaptation_premium_networks", None, per_net)
        for rec in prem.to_dict("records"):
            for col in (
                "premium_mean",
                "ttest_p",
                "wilcoxon_p",
                "nonstat_oracle_mean",
                "static_oracle_mean",
            ):
                put(_key("premium", rec["condition"], rec["stratum"], col), rec[col])
        report += [
            "## Adaptation premium (non-stationary oracle minus static oracle, full grids)",
            "",
            f"Static sweep: `{role['static'][0]}` (every point of it).",
            "",
            markdown_table(prem, PREMIUM_COLUMNS),
            "",
        ]
        if figures and not prem.empty:
            report += [
                link(F.adaptation_premium_figure(prem, fig_dir / "adaptation_premium.png")),
                "",
            ]
    if role["nonstationary"]:
        dw = []
        for n in role["nonstationary"]:
            w = weight_change_ratio(prepared[n])
            dw.append(w.assign(sweep=n)[["sweep", *w.columns]])
            for rec in w.to_dict("records"):
                put(_key("dw_ratio", n, rec["condition"], rec["stratum"]), rec["dw_ratio"])
        dw = pd.concat(dw, ignore_index=True)
        keep("weight_change", None, dw)
        report += [
            "## Weight change after the switch (phase 2 / phase 1 mean |Δw|, project statistic)",
            "",
            "Over the episodes that reached phase 2"
            + (
                "; unavailable (---) for sweeps without per-episode lists."
                if (dw["n_episodes"] == 0).any()
                else "."
            ),
            "",
            markdown_table(
                dw,
                {
                    "sweep": ("Sweep", "g"),
                    "condition": ("Condition", "g"),
                    "stratum": ("Stratum", "g"),
                    "n_episodes": ("Episodes", "g"),
                    "mean_dw_phase1": ("Phase 1", "g"),
                    "mean_dw_phase2": ("Phase 2", "g"),
                    "dw_ratio": ("Ratio", "g"),
                },
            ),
            "",
        ]
    if role["off_on"] and role["always"]:
        oo = pd.concat([prepared[n] for n in role["off_on"]], ignore_index=True)
        al = pd.concat([prepared[n] for n in role["always"]], ignore_index=True)
        ret = off_on_retention(oo[oo["protocol"] == "off_on"], al[al["protocol"] != "off_on"])
        keep("off_on_retention", None, ret)
        for rec in ret.to_dict("records"):
            tag = condition_label(rec["variant"], rec["switch_step"], None)
            for col in ("retention", "off_on_oracle", "always_oracle", "frac_off_on_positive"):
                put(_key("retention", tag, rec["stratum"], col), rec[col])
        report += [
            "## OFF→ON retention (phase-2 oracles)",
            "",
            markdown_table(ret, RETENTION_COLUMNS),
            "",
        ]
        if figures and not ret.empty:
            report += [link(F.retention_figure(ret, fig_dir / "off_on_retention.png")), ""]
    for n in role["dose_response"]:
        gains, rho = dose_response(prepared[n], max_steps=max_steps)
        keep("dose_response", n, gains)
        keep("dose_response_spearman", n, rho)
        for rec in rho.to_dict("records"):
            proto = "off_on" if rec["protocol"] == "off_on" else None
            put(_key("dose", n, rec["variant"], proto, rec["stratum"], "rho"), rec["rho"])
            put(_key("dose", n, rec["variant"], proto, rec["stratum"], "p_exact"), rec["p_exact"])
        for rec in gains.to_dict("records"):
            proto = "off_on" if rec["protocol"] == "off_on" else None
            tag = condition_label(rec["variant"], rec["switch_step"], None)
            put(_key("dose", tag, proto, rec["stratum"], "oracle_gain"), rec["oracle_gain"])
        report += [
            f"## Dose-response `{n}` (mean per-network max phase-2 Δr, η ≠ 0, by switch step)",
            "",
            markdown_table(
                gains,
                {
                    "variant": ("Variant", "g"),
                    "protocol": ("Protocol", "g"),
                    "stratum": ("Stratum", "g"),
                    "switch_step": ("Switch", "g"),
                    "duration": ("Post-switch steps", "g"),
                    "n_networks": ("N", "g"),
                    "oracle_gain": ("Max phase-2 Δr", "+2"),
                    "frac_improved": ("% > 0", "%"),
                },
            ),
            "",
            "Spearman ρ of the means against the post-switch duration, with the one-sided "
            "exact permutation p (n = number of switch steps).",
            "",
            markdown_table(
                rho,
                {
                    "variant": ("Variant", "g"),
                    "protocol": ("Protocol", "g"),
                    "stratum": ("Stratum", "g"),
                    "n_switch_steps": ("Switch steps", "g"),
                    "rho": ("Spearman ρ", "d"),
                    "p_exact": ("exact p (one-sided)", "p"),
                    "rho_networks": ("ρ (networks)", "d"),
                    "p_networks": ("p", "p"),
                },
            ),
            "",
        ]
        if figures and not gains.empty:
            report += [
                link(
                    F.dose_response_figure(
                        gains, fig_dir / f"dose_response_{_slug(n)}.png", title=n
                    )
                ),
                "",
            ]
    for n in role["unsolved"]:
        if not {"lengths", "baseline_lengths"} <= set(getattr(sweeps[n], "columns", ())):
            report += [
                f"## Unsolved fraction `{n}`",
                "",
                "Unavailable: the sweep has no per-episode lengths (an imported sweep of "
                "per-row means, or a prepared frame).",
                "",
            ]
            continue
        curves = unsolved_fraction(sweeps[n], max_steps, prepared[n])
        keep("unsolved", n, curves)
        at = curves[curves["t"].isin([max_steps * k // 5 for k in range(1, 6)])]
        report += [
            f"## Unsolved fraction `{n}`",
            "",
            markdown_table(
                at,
                {
                    "condition": ("Condition", "g"),
                    "stratum": ("Stratum", "g"),
                    "t": ("Step", "g"),
                    "unsolved_baseline": ("Baseline", "%"),
                    "unsolved_oracle": ("Oracle", "%"),
                    "n_episodes": ("Episodes", "g"),
                },
            ),
            "",
        ]
        if figures and not curves.empty:
            p = prepared[n]
            for cond in curves["condition"].astype(str).unique():
                sw = p.loc[p["condition"] == cond, "switch_step"].dropna().unique()
                path = F.unsolved_figure(
                    curves[curves["condition"] == cond],
                    fig_dir / f"unsolved_{_slug(n, cond)}.png",
                    switch_step=float(sw[0]) if len(sw) == 1 else None,
                    title=f"{n} {cond}",
                )
                report.append(link(path))
            report.append("")
    if pools:
        dev, rnd = _split_pools(pools)
        comp = competence_rates(dev, rnd)
        keep("competence", None, comp)
        put("competence.developmental", comp["competent_fraction"].iloc[0])
        put("competence.random", comp["competent_fraction"].iloc[1])
        put("competence.ratio", comp["ratio_vs_random"].iloc[0])
        report += [
            "## Competence of developmental vs random networks",
            "",
            "Denominators: the valid networks of each pool (STATISTICS.md 13).",
            "",
            markdown_table(
                comp,
                {
                    "pool": ("Pool", "g"),
                    "n": ("N", "g"),
                    "n_invalid": ("Invalid", "g"),
                    "n_competent": ("Competent", "g"),
                    "competent_fraction": ("Fraction", "%"),
                    "ratio_vs_random": ("Ratio vs random", "g"),
                    **{f"n_{k}": (k, "g") for k in STRATA},
                },
            ),
            "",
        ]
    report += [NOTES]

    for table_name, parts in collected.items():
        pd.concat(parts, ignore_index=True).to_csv(tables_dir / f"{table_name}.csv", index=False)
    (out / "report.md").write_text("\n".join(report) + "\n")
    return metrics
