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

from ...envs.tasks import STRATA
from .across_sweeps import (
    adaptation_premium,
    competence_rates,
    dose_response,
    off_on_retention,
    unsolved_fraction,
    weight_change_ratio,
)
from .per_network import network_table
from .per_stratum import oracle_eta_distribution, point_gains, stratum_table
from .preparing import condition_label, prepare

# --------------------------------------------------------------------------- the driver

ROLES = ("static", "nonstationary", "off_on", "always", "dose_response", "unsolved")
HEADLINE = (
    "n_networks",
    "oracle_gain",
    "frac_improved",
    "best_fixed_gain",
    "regret",
    "cv_oracle_gain",
    "cv_fixed_gain",
    "cv_regret",
    "cv_advantage_share",
    "harm_rate",
    "harm_mean_normalised",
    "cohens_d",
    "mw_p",
    "eps2_eta",
    "eps2_decay",
    "capture",
    "transition_rate",
    "frac_oracle_eta_neg",
    "frac_oracle_eta_pos",
)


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
        return f"{v:.4g}"
    return str(v)


def markdown_table(table: pd.DataFrame, columns: Mapping[str, tuple[str, str]]) -> str:
    """A Markdown table of ``table``: ``columns`` maps a column to (header, format) with
    format one of ``g`` (general), ``%`` (fraction as percent), ``+`` (signed, 1 decimal),
    ``d`` / ``3`` (signed, 2 / 3 decimals), ``p`` (p-value). NaN cells print ``---``."""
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


STRATUM_COLUMNS = {
    "condition": ("Condition", "g"),
    "stratum": ("Stratum", "g"),
    "n_networks": ("N", "g"),
    "baseline_mean": ("Baseline", "g"),
    "oracle_gain": ("Oracle Δr", "+"),
    "frac_improved": ("% Impr.", "%"),
    "best_fixed_eta": ("Best η", "g"),
    "best_fixed_decay": ("Best λ", "g"),
    "best_fixed_gain": ("Fixed Δr", "+"),
    "regret": ("Regret", "%"),
}
CV_COLUMNS = {
    "condition": ("Condition", "g"),
    "stratum": ("Stratum", "g"),
    "cv_oracle_gain": ("CV oracle Δr", "+"),
    "cv_fixed_eta": ("CV fixed η", "g"),
    "cv_fixed_decay": ("CV fixed λ", "g"),
    "cv_fixed_gain": ("CV fixed Δr", "+"),
    "cv_regret": ("CV regret", "%"),
    "cv_advantage_share": ("Advantage kept", "%"),
}
HARM_COLUMNS = {
    "condition": ("Condition", "g"),
    "stratum": ("Stratum", "g"),
    "n_plastic_pairs": ("Plastic pairs", "g"),
    "harm_rate": ("Harm rate", "%"),
    "harm_mean_gain": ("Mean harm Δr", "+"),
    "harm_mean_normalised": ("Normalised", "3"),
    "capture": ("Capture", "%"),
    "transition_rate": ("Reach top", "%"),
    "frac_baseline_top": ("Top at baseline", "%"),
}
D_COLUMNS = {
    "condition": ("Condition", "g"),
    "stratum": ("Stratum", "g"),
    "cohens_d": ("d", "d"),
    "d_ci_low": ("CI low", "d"),
    "d_ci_high": ("CI high", "d"),
    "mw_p": ("MW p", "p"),
    "eps2_eta": ("ε² η", "%"),
    "kw_eta_p": ("p η", "p"),
    "eps2_decay": ("ε² λ", "%"),
    "kw_decay_p": ("p λ", "p"),
}
ETA_COLUMNS = {
    "condition": ("Condition", "g"),
    "stratum": ("Stratum", "g"),
    "frac_oracle_eta_neg": ("Oracle η<0", "%"),
    "frac_oracle_eta_zero": ("η=0", "%"),
    "frac_oracle_eta_pos": ("η>0", "%"),
    "n_improved": ("Improved", "g"),
    "frac_oracle_eta_neg_improved": ("η<0 (impr.)", "%"),
    "frac_oracle_eta_pos_improved": ("η>0 (impr.)", "%"),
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


def analyze(
    sweeps: Mapping[str, pd.DataFrame],
    out_dir: str | Path,
    pools: Mapping[str, pd.DataFrame] | None = None,
    roles: Mapping[str, str | Iterable[str]] | None = None,
    ceiling: float = 500.0,
    top_threshold: float = 475.0,
    scale: float = 500.0,
    max_steps: int = 500,
    n_boot: int = 1000,
    seed: int = 0,
    figures: bool = True,
) -> dict[str, float]:
    """Compute every statistic, write ``tables/*.csv``, ``report.md`` and ``figures/*.png``
    under ``out_dir``, and return the headline metrics as a flat {name: float} dict.

    ``sweeps`` maps a sweep name to its frame (raw or prepared; raw is needed for the
    unsolved-fraction curves). Per sweep, whatever the roles: the per-(condition, stratum)
    statistics of :func:`stratum_table`, the per-point gains, the oracle point per network
    and the oracle-eta distribution, plus figures (one heatmap per condition and stratum,
    Cohen's d, oracle eta).

    ``roles`` (all optional; a value is a sweep name or a list of names) enables the
    cross-sweep statistics:

    * ``static`` (one sweep) with ``nonstationary`` (one or more; each condition, i.e.
      variant / switch step, separately): the adaptation premium, and the phase-2 /
      phase-1 weight-change ratio of the non-stationary sweeps;
    * ``off_on`` with ``always``: OFF->ON retention, paired by (variant, switch step);
    * ``dose_response``: default every sweep with several switch steps for one (variant,
      protocol);
    * ``unsolved``: the sweeps whose unsolved-fraction curves are drawn; default every raw
      sweep when ``ceiling`` <= 0 (Acrobot), else none.

    ``pools``: ``{"developmental": pool, "random": pool}`` (or one pool frame holding both
    sources, told apart by ``source == "random"``) for the competence rates.

    ``ceiling`` (CartPole 500, Acrobot 0), ``top_threshold`` (the top stratum's lower bound:
    CartPole 475, Acrobot -100), ``scale`` (harm normaliser, 500), ``max_steps`` (episode
    cap, for the unsolved curves), ``n_boot`` / ``seed`` (Cohen's d bootstrap).

    Metric names: ``<sweep>.<condition>.<stratum>.<statistic>`` (the condition is left out
    for a single-condition sweep) for the :data:`HEADLINE` statistics;
    ``premium.<condition>.<stratum>.{premium,wilcoxon_p}``,
    ``dw_ratio.<sweep>.<condition>.<stratum>``,
    ``retention.<variant>_s<switch>.<stratum>.{retention,frac_improved_off_on}``,
    ``dose.<sweep>.<variant>[.off_on].<stratum>.{rho,p}`` and
    ``competence.{developmental,random,ratio}``. Non-finite values are left out.
    """
    from . import figures as F

    out = Path(out_dir)
    tables_dir, fig_dir = out / "tables", out / "figures"
    tables_dir.mkdir(parents=True, exist_ok=True)
    if figures:
        fig_dir.mkdir(parents=True, exist_ok=True)
    if not sweeps:
        raise ValueError("analyze needs at least one sweep")
    prepared = {name: prepare(f) for name, f in sweeps.items()}
    role = _resolve_roles(roles, sweeps, prepared, ceiling)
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
        pts = point_gains(p)
        st = stratum_table(p, ceiling, top_threshold, scale, n_boot, seed, nets, pts)
        dist = oracle_eta_distribution(p, nets)
        keep("strata", name, st)
        keep("points", name, pts)
        keep("oracle_eta", name, dist)
        keep("network_oracle", name, nets)
        conds = list(st["condition"].astype(str).unique())
        # the paper's "---": no fixed plastic setting helps (frozen point best, or gain <= 0)
        shown = st.copy()
        frozen = ~shown["best_fixed_plastic"].astype(bool) | (shown["best_fixed_gain"] <= 0)
        shown.loc[frozen, ["best_fixed_eta", "best_fixed_decay"]] = np.nan
        for rec in st.to_dict("records"):
            cond = rec["condition"] if len(conds) > 1 else None
            for col in HEADLINE:
                put(_key(name, cond, rec["stratum"], col), rec.get(col))
        report += [
            f"## Sweep `{name}`",
            "",
            f"{nets['network_id'].nunique():,} networks, {len(p):,} rows, "
            f"{pts[['eta', 'decay']].drop_duplicates().shape[0]} grid points, "
            f"conditions: {', '.join(conds)}.",
            "",
            "### Oracle, best fixed point and regret",
            "",
            markdown_table(shown, STRATUM_COLUMNS),
            "",
            "### Split-half cross-validation (choose on odd episodes, score on even)",
            "",
            markdown_table(st, CV_COLUMNS),
            "",
            "### Harm, ceiling-corrected capture and stratum transitions",
            "",
            markdown_table(st, HARM_COLUMNS),
            "",
            "### Anti-Hebbian vs Hebbian (Cohen's d) and Kruskal-Wallis ε²",
            "",
            markdown_table(st, D_COLUMNS),
            "",
            "### Oracle η sign",
            "",
            markdown_table(st, ETA_COLUMNS),
            "",
        ]
        if figures:
            for cond in conds:
                tag = _slug(name, cond if len(conds) > 1 else None)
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
            report.append("")

    # ---- cross-sweep statistics
    if role["static"] and role["nonstationary"]:
        static = prepared[role["static"][0]]
        ns = pd.concat([prepared[n] for n in role["nonstationary"]], ignore_index=True)
        per_net, prem = adaptation_premium(ns, static)
        keep("adaptation_premium", None, prem)
        keep("adaptation_premium_networks", None, per_net)
        for rec in prem.to_dict("records"):
            put(_key("premium", rec["condition"], rec["stratum"], "premium"), rec["premium"])
            put(_key("premium", rec["condition"], rec["stratum"], "wilcoxon_p"), rec["wilcoxon_p"])
        report += [
            "## Adaptation premium (non-stationary minus static oracle gain)",
            "",
            markdown_table(
                prem,
                {
                    "condition": ("Condition", "g"),
                    "stratum": ("Stratum", "g"),
                    "n_networks": ("N", "g"),
                    "ns_oracle_gain": ("NS oracle Δr", "+"),
                    "static_oracle_gain": ("Static oracle Δr", "+"),
                    "premium": ("Premium", "+"),
                    "premium_median": ("Median", "+"),
                    "frac_positive": ("% positive", "%"),
                    "wilcoxon_p": ("Wilcoxon p", "p"),
                },
            ),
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
            "## Weight change after the switch (phase 2 / phase 1 mean |Δw|)",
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
            put(_key("retention", tag, rec["stratum"], "retention"), rec["retention"])
            put(
                _key("retention", tag, rec["stratum"], "frac_improved_off_on"),
                rec["frac_improved_off_on"],
            )
        report += [
            "## OFF→ON retention",
            "",
            markdown_table(
                ret,
                {
                    "variant": ("Variant", "g"),
                    "switch_step": ("Switch", "g"),
                    "stratum": ("Stratum", "g"),
                    "n_networks": ("N", "g"),
                    "off_on_gain": ("OFF→ON Δr", "+"),
                    "always_gain": ("Always-on Δr", "+"),
                    "retention": ("Retention", "%"),
                    "frac_improved_off_on": ("% impr. OFF→ON", "%"),
                    "frac_improved_always": ("% impr. always", "%"),
                },
            ),
            "",
        ]
    for n in role["dose_response"]:
        gains, rho = dose_response(prepared[n])
        keep("dose_response", n, gains)
        keep("dose_response_spearman", n, rho)
        for rec in rho.to_dict("records"):
            proto = "off_on" if rec["protocol"] == "off_on" else None
            put(_key("dose", n, rec["variant"], proto, rec["stratum"], "rho"), rec["rho"])
            put(_key("dose", n, rec["variant"], proto, rec["stratum"], "p"), rec["p"])
        report += [
            f"## Dose-response `{n}` (oracle Δr by switch step)",
            "",
            markdown_table(
                gains,
                {
                    "variant": ("Variant", "g"),
                    "protocol": ("Protocol", "g"),
                    "stratum": ("Stratum", "g"),
                    "switch_step": ("Switch", "g"),
                    "n_networks": ("N", "g"),
                    "oracle_gain": ("Oracle Δr", "+"),
                    "frac_improved": ("% Impr.", "%"),
                },
            ),
            "",
            markdown_table(
                rho,
                {
                    "variant": ("Variant", "g"),
                    "protocol": ("Protocol", "g"),
                    "stratum": ("Stratum", "g"),
                    "n_switch_steps": ("Switch steps", "g"),
                    "rho": ("Spearman ρ", "d"),
                    "p": ("p", "p"),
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
            markdown_table(
                comp,
                {
                    "pool": ("Pool", "g"),
                    "n": ("N", "g"),
                    "n_competent": ("Competent", "g"),
                    "competent_fraction": ("Fraction", "%"),
                    "ratio_vs_random": ("Ratio vs random", "g"),
                    **{f"n_{k}": (k, "g") for k in STRATA},
                },
            ),
            "",
        ]

    for table_name, parts in collected.items():
        pd.concat(parts, ignore_index=True).to_csv(tables_dir / f"{table_name}.csv", index=False)
    (out / "report.md").write_text("\n".join(report) + "\n")
    return metrics
