"""``morphoplast compare experiment=NAME``: a campaign's conditions side by side.

Reads every finished (condition, seed) run of the MLflow experiment and writes a Markdown
report with PNG figures (also logged to MLflow as the experiment's ``compare`` run), with
the statistics of spec section 7 as the published numbers were computed
(``/work/shared/spec/STATISTICS.md`` 14):

* final fitness (the last generation's best) per condition; per pair of conditions the
  two-sided Mann-Whitney U (scipy defaults), its Bonferroni correction (p x the number of
  pairs, capped at 1) and Cohen's d = (mean a - mean b) / sqrt((sa^2 + sb^2) / 2) with
  POPULATION SDs (ddof 0), as published;
* generations to reach a fitness level L: m(g) = the median over the condition's runs of
  best_fitness at generation g (g = 0 the initial population), the answer the first g with
  m(g) >= L, -1 if none (runs that never reach L are neither dropped nor imputed); the
  same for L = 90% of the final median (``convergence_gen_90pct``);
* convergence curves (median and IQR over seeds);
* the evolved eta (final best of each run) with the exact two-sided binomial sign test
  (k = #eta < 0 of n = #eta != 0), the eta trajectories (median and 25/75 percentiles of
  ``best_eta`` and ``mean_eta`` per generation);
* the final bests' neuron and connection counts with uncorrected Mann-Whitney tests;
* how often the best eta's sign changed after the top fitness was first reached;
* condition D (EXTENSIONS.md E2): eta as for C, and each co-evolved rule parameter X
  (``best_rule.X``) the same way: final best values with the sign test, how often the
  sign changed after the top fitness, trajectories.
"""

from __future__ import annotations

from itertools import combinations
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import pandas as pd  # noqa: E402
from omegaconf import DictConfig  # noqa: E402
from scipy import stats  # noqa: E402

from . import tracking  # noqa: E402
from .errors import UsageError  # noqa: E402
from .figures import band_plot  # noqa: E402

CURVES = ("best_fitness", "median_fitness", "best_eta", "mean_eta")
FINAL = ("best_fitness", "best_neurons", "best_edges", "best_eta", "best_decay", "best_reward")
EVOLVED = ("C", "D")  # the conditions whose eta and lambda are genes
RULE_GENE = "best_rule."  # condition D's per-generation metrics: best_rule.X, mean_rule.X


def load_campaign(uri: str, experiment: str) -> tuple[pd.DataFrame, dict[str, dict]]:
    """One row per finished run (final values), and per-run curves by metric name."""
    client = tracking.client_for(uri)
    exp = client.get_experiment_by_name(experiment)
    if exp is None:
        raise UsageError(f"no MLflow experiment {experiment!r} at {uri}")
    runs = client.search_runs(
        [exp.experiment_id], filter_string="tags.condition != ''", max_results=10_000
    )
    rows, curves = [], {}
    for run in runs:
        if not tracking.is_done(run):
            continue
        key = run.data.tags[tracking.KEY_TAG]
        row = {
            "key": key,
            "condition": run.data.tags["condition"],
            "seed": int(run.data.tags["seed"]),
            "run_id": run.info.run_id,
        }
        row |= {m: run.data.metrics.get(m, np.nan) for m in FINAL}
        genes = sorted(m for m in run.data.metrics if m.startswith(RULE_GENE))
        row |= {m: run.data.metrics[m] for m in genes}
        curves[key] = {}
        for metric in (*CURVES, *genes, *(g.replace("best_", "mean_", 1) for g in genes)):
            history = sorted(
                client.get_metric_history(run.info.run_id, metric), key=lambda m: m.step
            )
            curves[key][metric] = np.array([m.value for m in history])
        row["generations"] = len(curves[key]["best_fitness"]) - 1
        rows.append(row)
    if not rows:
        raise UsageError(f"experiment {experiment!r} has no finished campaign runs")
    table = pd.DataFrame(rows).sort_values(["condition", "seed"]).reset_index(drop=True)
    return table, curves


def generations_to_reach(curve: np.ndarray, level: float) -> float:
    """The first generation at which one run's ``curve`` reaches ``level``; -1 if never."""
    hit = np.flatnonzero(np.asarray(curve, dtype=np.float64) >= level)
    return float(hit[0]) if hit.size else -1.0


def median_curve(curves: list[np.ndarray]) -> np.ndarray:
    """m(g): the median over runs at each generation (runs of unequal length: over the
    runs that have generation g)."""
    if not curves:
        return np.zeros(0)
    n = max(len(c) for c in curves)
    stack = np.array(
        [np.pad(np.asarray(c, float), (0, n - len(c)), constant_values=np.nan) for c in curves]
    )
    with np.errstate(all="ignore"):
        return np.nanmedian(stack, axis=0)


def generations_to_level(curves: list[np.ndarray], level: float) -> int:
    """STATISTICS.md 14: the first generation g with median-over-runs best fitness m(g) >=
    ``level``, -1 if none. Every run counts at every generation (a run that never reaches
    the level keeps pulling the median down; it is not dropped)."""
    hit = np.flatnonzero(median_curve(curves) >= level)
    return int(hit[0]) if hit.size else -1


def level_table(curves: dict, by_condition: dict[str, list], level: float) -> pd.DataFrame:
    """Per condition: ``runs``, ``generations_to_level`` (the median-curve rule at
    ``level``), ``runs_never_reaching`` (runs whose own curve never reaches it),
    ``final_median`` (m at the last generation), ``level_90pct`` (= 0.9 x final_median) and
    ``convergence_gen_90pct`` (the median-curve rule at that level)."""
    rows = []
    for cond, keys in by_condition.items():
        cs = [curves[k]["best_fitness"] for k in keys]
        m = median_curve(cs)
        final = float(m[-1]) if m.size else np.nan
        rows.append(
            {
                "condition": cond,
                "runs": len(cs),
                "level": level,
                "generations_to_level": generations_to_level(cs, level),
                "runs_never_reaching": int(sum(generations_to_reach(c, level) < 0 for c in cs)),
                "final_median": final,
                "level_90pct": 0.9 * final,
                "convergence_gen_90pct": generations_to_level(cs, 0.9 * final) if cs else -1,
            }
        )
    return pd.DataFrame(rows)


def cohens_d_population(x: np.ndarray, y: np.ndarray) -> float:
    """(mean x - mean y) / sqrt((sx^2 + sy^2) / 2) with population SDs (ddof 0), the
    published co-evolution d; 0 for two identical constant groups, NaN when the SDs are 0
    and the means differ, or a group is empty."""
    x, y = np.asarray(x, float), np.asarray(y, float)
    if not (x.size and y.size):
        return np.nan
    pooled = np.sqrt((x.var() + y.var()) / 2.0)
    diff = x.mean() - y.mean()
    if pooled == 0:
        return 0.0 if diff == 0 else np.nan
    return float(diff / pooled)


def _mw(x: np.ndarray, y: np.ndarray) -> tuple[float, float]:
    if not (x.size and y.size):
        return np.nan, np.nan
    if np.unique(np.concatenate([x, y])).size == 1:  # all equal: no difference at all
        return x.size * y.size / 2, 1.0
    res = stats.mannwhitneyu(x, y, alternative="two-sided")
    return float(res.statistic), float(res.pvalue)


def final_fitness_tests(table: pd.DataFrame, column: str = "best_fitness") -> pd.DataFrame:
    """Per pair (a, b) of conditions (ascending): ``U``, ``p`` (two-sided Mann-Whitney U,
    scipy defaults: asymptotic with continuity and tie correction for 30 runs),
    ``p_bonferroni`` = min(1, p x number of pairs), ``cohens_d`` (population SDs, a - b),
    ``median_a`` / ``median_b``, ``mean_a`` / ``mean_b``."""
    groups = {c: g[column].dropna().to_numpy() for c, g in table.groupby("condition")}
    pairs = list(combinations(sorted(groups), 2))
    rows = []
    for a, b in pairs:
        x, y = groups[a], groups[b]
        u, p = _mw(x, y)
        rows.append(
            {
                "metric": column,
                "a": a,
                "b": b,
                "U": u,
                "p": p,
                "p_bonferroni": min(1.0, p * len(pairs)) if np.isfinite(p) else np.nan,
                "cohens_d": cohens_d_population(x, y),
                "median_a": float(np.median(x)) if x.size else np.nan,
                "median_b": float(np.median(y)) if y.size else np.nan,
                "mean_a": float(np.mean(x)) if x.size else np.nan,
                "mean_b": float(np.mean(y)) if y.size else np.nan,
            }
        )
    cols = ["metric", "a", "b", "U", "p", "p_bonferroni", "cohens_d"]
    return pd.DataFrame(rows, columns=[*cols, "median_a", "median_b", "mean_a", "mean_b"])


def _sign(v: float) -> int:
    return int(np.sign(v))


def _signs_after_top(best_fitness, best_eta):
    """(sign at the first generation whose best fitness equals the run's maximum, signs of
    the later generations), or None for an empty or too short run."""
    f = np.asarray(best_fitness, dtype=np.float64)
    e = np.asarray(best_eta, dtype=np.float64)
    if f.size == 0 or e.size == 0:
        return None
    g0 = int(np.flatnonzero(f == np.nanmax(f))[0])
    if g0 >= e.size:
        return None
    return np.sign(e[g0]), np.sign(e[g0 + 1 :])


def sign_changed_after_top(best_fitness: np.ndarray, best_eta: np.ndarray) -> bool:
    """Whether the run's final best eta has another sign (positive / negative / zero) than
    the best eta at the first generation whose best fitness equals the run's maximum: the
    published count (issue 8: 11 of the 30 published CartPole C runs)."""
    signs = _signs_after_top(best_fitness, best_eta)
    return bool(signs is not None and signs[1].size and signs[1][-1] != signs[0])


def sign_flipped_after_top(best_fitness: np.ndarray, best_eta: np.ndarray) -> bool:
    """Whether the best eta's sign differs from that at the first top generation in *any*
    later generation (a run may flip and flip back: flipped, not changed)."""
    signs = _signs_after_top(best_fitness, best_eta)
    return bool(signs is not None and np.any(signs[1] != signs[0]))


def sign_change_table(curves: dict, by_condition: dict[str, list]) -> pd.DataFrame:
    """Per condition: ``runs``, ``sign_changed`` (runs whose final best eta has another sign
    than when the top fitness was first reached), ``sign_flipped`` (runs whose best eta
    had another sign in any generation after that) and ``has_eta`` (False when every
    best_eta of the condition is 0, e.g. condition A: the counts do not apply)."""
    rows = []
    for cond, keys in by_condition.items():
        etas = [curves[k]["best_eta"] for k in keys]
        has_eta = any(np.any(np.asarray(e) != 0) for e in etas)
        row = {"condition": cond, "runs": len(keys), "has_eta": has_eta}
        for column, test in (("sign_changed", sign_changed_after_top),
                             ("sign_flipped", sign_flipped_after_top)):  # fmt: skip
            count = sum(test(curves[k]["best_fitness"], curves[k]["best_eta"]) for k in keys)
            row[column] = int(count) if has_eta else None
        rows.append(row)
    return pd.DataFrame(
        rows, columns=["condition", "runs", "has_eta", "sign_changed", "sign_flipped"]
    )


def eta_trajectory(
    curves: dict, keys: list, metrics: tuple[str, ...] = ("best_eta", "mean_eta")
) -> pd.DataFrame:
    """Per generation: median and 25 / 75 percentiles over runs of ``best_eta`` and
    ``mean_eta`` (the published eta trajectory), or of other ``metrics``."""
    out = {}
    for metric in metrics:
        stack = _stack(curves, keys, metric)
        if stack.size == 0:
            continue
        with np.errstate(all="ignore"):
            q = np.nanpercentile(stack, [25, 50, 75], axis=0)
        out |= {f"{metric}_q25": q[0], f"{metric}_median": q[1], f"{metric}_q75": q[2]}
    t = pd.DataFrame(out)
    t.insert(0, "generation", np.arange(len(t)))
    return t


def rule_gene_names(table: pd.DataFrame) -> list[str]:
    """The co-evolved rule parameters of a campaign (condition D), by name."""
    return sorted(c[len(RULE_GENE) :] for c in table.columns if c.startswith(RULE_GENE))


def rule_gene_table(table: pd.DataFrame, curves: dict, by_condition: dict) -> pd.DataFrame:
    """Per condition with rule genes and per parameter X: the sign test of the final best
    values (k = #X < 0 of n = #X != 0), their median, and in how many runs the final best
    X has another sign than when the top fitness was first reached."""
    rows = []
    for name in rule_gene_names(table):
        metric = RULE_GENE + name
        for cond, keys in by_condition.items():
            values = table.loc[table.condition == cond, metric].to_numpy(dtype=np.float64)
            if not np.isfinite(values).any():
                continue
            test = sign_test(values)
            changed = sum(
                sign_changed_after_top(curves[k]["best_fitness"], curves[k][metric])
                for k in keys
                if metric in curves[k]
            )
            rows.append(
                {
                    "condition": cond,
                    "parameter": name,
                    "runs": test["runs"],
                    "negative": test["negative"],
                    "positive": test["positive"],
                    "sign_test_p": test["p"],
                    "median": test["median_eta"],
                    "sign_changed": int(changed),
                }
            )
    return pd.DataFrame(rows)


def _stack(curves: dict, keys, metric: str) -> np.ndarray:
    arrays = [curves[k][metric] for k in keys]
    if not arrays:
        return np.zeros((0, 0))
    n = max(a.size for a in arrays)
    return np.array([np.pad(a, (0, n - a.size), constant_values=np.nan) for a in arrays])


def mann_whitney(table: pd.DataFrame, column: str) -> list[dict]:
    """Uncorrected two-sided Mann-Whitney U per pair of conditions (the structure tests:
    neuron and connection counts of the final bests)."""
    out = []
    groups = {c: g[column].dropna().to_numpy() for c, g in table.groupby("condition")}
    for a, b in combinations(sorted(groups), 2):
        x, y = groups[a], groups[b]
        u, p = _mw(x, y)
        out.append(
            {
                "metric": column,
                "a": a,
                "b": b,
                "U": u,
                "p": p,
                "median_a": float(np.median(x)) if x.size else np.nan,
                "median_b": float(np.median(y)) if y.size else np.nan,
            }
        )
    return out


def sign_test(etas: np.ndarray) -> dict:
    """Exact two-sided binomial test (p = 0.5) of k = #(eta < 0) among n = #(eta != 0)."""
    etas = etas[np.isfinite(etas)]
    negative = int((etas < 0).sum())
    nonzero = int((etas != 0).sum())
    p = float(stats.binomtest(negative, nonzero, 0.5).pvalue) if nonzero else 1.0
    return {
        "runs": int(etas.size),
        "negative": negative,
        "positive": nonzero - negative,
        "median_eta": float(np.median(etas)) if etas.size else np.nan,
        "p": p,
    }


def _markdown_table(df: pd.DataFrame) -> str:
    if df.empty:
        return "(none)\n"
    cols = list(df.columns)
    lines = ["| " + " | ".join(cols) + " |", "|" + "---|" * len(cols)]
    for _, row in df.iterrows():
        cells = [f"{v:.4g}" if isinstance(v, float) else str(v) for v in row]
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


def _fmt_table(df: pd.DataFrame, columns: dict[str, str] | None = None) -> str:
    return _markdown_table(df if columns is None else df[list(columns)].rename(columns=columns))


def compare_campaign(uri: str, experiment: str, out: Path, level: float = 0.75) -> Path:
    table, curves = load_campaign(uri, experiment)
    out.mkdir(parents=True, exist_ok=True)
    table["generations_to_level"] = [
        generations_to_reach(curves[k]["best_fitness"], level) for k in table["key"]
    ]
    conditions = sorted(table["condition"].unique())
    by_condition = {c: table.loc[table.condition == c, "key"].tolist() for c in conditions}

    summary = (
        table.groupby("condition")
        .agg(
            runs=("seed", "size"),
            final_fitness_median=("best_fitness", "median"),
            final_fitness_q25=("best_fitness", lambda s: s.quantile(0.25)),
            final_fitness_q75=("best_fitness", lambda s: s.quantile(0.75)),
            neurons_median=("best_neurons", "median"),
            edges_median=("best_edges", "median"),
        )
        .reset_index()
    )
    levels = level_table(curves, by_condition, level)
    final_tests = final_fitness_tests(table)
    tests = pd.DataFrame(
        [t for col in ("best_neurons", "best_edges") for t in mann_whitney(table, col)]
    )
    signs = sign_change_table(curves, by_condition)
    evolved_conditions = [c for c in EVOLVED if c in by_condition]
    eta_tests = {
        c: sign_test(table.loc[table.condition == c, "best_eta"].to_numpy())
        for c in evolved_conditions
    }
    trajectories = {c: eta_trajectory(curves, by_condition[c]) for c in evolved_conditions}
    genes = rule_gene_names(table)
    gene_table = rule_gene_table(table, curves, by_condition)

    figures = []
    fig, ax = plt.subplots(figsize=(7, 4))
    band_plot(
        ax,
        {c: _stack(curves, by_condition[c], "best_fitness") for c in conditions},
        "best fitness",
        f"{experiment}: convergence (median, IQR over seeds)",
    )
    ax.axhline(level, color="grey", ls=":", lw=0.8)
    fig.tight_layout()
    figures.append(out / "convergence.png")
    fig.savefig(figures[-1], dpi=130)
    plt.close(fig)

    if evolved_conditions:
        fig, axes = plt.subplots(1, 2, figsize=(11, 4))
        for ax, metric, title in (
            (axes[0], "best_eta", "best individual's eta"),
            (axes[1], "mean_eta", "population mean eta"),
        ):
            bands = {c: _stack(curves, by_condition[c], metric) for c in evolved_conditions}
            band_plot(ax, bands, "eta", title)
            ax.axhline(0.0, color="red", ls="--", lw=0.8)
        fig.tight_layout()
        figures.append(out / "eta_trajectories.png")
        fig.savefig(figures[-1], dpi=130)
        plt.close(fig)
    if genes:
        fig, axes = plt.subplots(1, len(genes), figsize=(3.6 * len(genes), 3.6), squeeze=False)
        gene_conditions = sorted(gene_table["condition"].unique())
        for ax, name in zip(axes[0], genes, strict=True):
            bands = {c: _stack(curves, by_condition[c], RULE_GENE + name) for c in gene_conditions}
            band_plot(ax, bands, name, f"best individual's {name}")
            ax.axhline(0.0, color="red", ls="--", lw=0.8)
        fig.tight_layout()
        figures.append(out / "rule_gene_trajectories.png")
        fig.savefig(figures[-1], dpi=130)
        plt.close(fig)

    fig, axes = plt.subplots(1, 3, figsize=(12, 3.6))
    for ax, col in zip(axes, ("best_fitness", "best_neurons", "best_edges"), strict=True):
        ax.boxplot(
            [table.loc[table.condition == c, col].dropna() for c in conditions],
            tick_labels=conditions,
        )
        ax.set_title(f"final {col.replace('_', ' ')}")
    fig.tight_layout()
    figures.append(out / "final_distributions.png")
    fig.savefig(figures[-1], dpi=130)
    plt.close(fig)

    table.to_csv(out / "runs.csv", index=False)
    tests.to_csv(out / "tests.csv", index=False)
    final_tests.to_csv(out / "final_fitness_tests.csv", index=False)
    levels.to_csv(out / "generations_to_level.csv", index=False)
    signs.to_csv(out / "eta_sign_changes.csv", index=False)
    csvs = [
        out / "runs.csv",
        out / "tests.csv",
        out / "final_fitness_tests.csv",
        out / "generations_to_level.csv",
        out / "eta_sign_changes.csv",
    ]
    for cond, trajectory in trajectories.items():  # C's file keeps its published name
        csvs.append(out / ("eta_trajectory.csv" if cond == "C" else f"eta_trajectory_{cond}.csv"))
        trajectory.to_csv(csvs[-1], index=False)
    if genes:
        gene_table.to_csv(out / "rule_genes.csv", index=False)
        csvs.append(out / "rule_genes.csv")
        for cond in sorted(gene_table["condition"].unique()):
            metrics = [f"{kind}{name}" for name in genes for kind in (RULE_GENE, "mean_rule.")]
            csvs.append(out / f"rule_gene_trajectory_{cond}.csv")
            eta_trajectory(curves, by_condition[cond], tuple(metrics)).to_csv(csvs[-1], index=False)
    report = out / "report.md"
    shown_signs = signs.assign(
        **{
            column: [
                f"{int(getattr(r, column))} / {r.runs}" if r.has_eta else "n/a"
                for r in signs.itertuples()
            ]
            for column in ("sign_changed", "sign_flipped")
        }
    )
    parts = [
        f"# Campaign `{experiment}`\n",
        f"{len(table)} finished runs; conditions {', '.join(conditions)}; "
        f"generations per run: {sorted(table.generations.unique().tolist())}.\n",
        "## Final fitness (last generation's best) and final best size\n",
        _markdown_table(summary),
        "## Final fitness: Mann-Whitney U per pair, Bonferroni, Cohen's d\n",
        "Two-sided Mann-Whitney U (scipy defaults); Bonferroni p = min(1, p x "
        f"{len(final_tests)} pairs); Cohen's d = (mean a - mean b) / sqrt((sa^2 + sb^2) / 2) "
        "with population SDs (ddof 0), as published.\n",
        _markdown_table(final_tests),
        "## Generations to reach a fitness level\n",
        f"m(g) = median over the runs of best fitness at generation g (0 = the initial "
        f"population); generations to level = the first g with m(g) >= {level} (-1: never). "
        "Runs that never reach the level are kept in the median, not dropped; "
        "`convergence_gen_90pct` uses the level 0.9 x m(last generation).\n",
        _markdown_table(levels),
        "## Mann-Whitney U tests of the final bests' size (two-sided, uncorrected)\n",
        _markdown_table(tests),
        "## Sign of the best η after the top fitness was first reached\n",
        "Per run: g0 = the first generation whose best fitness equals the run's maximum. "
        "Changed: the final best η has another sign (positive / negative / zero) than at "
        "g0 (the published count). Flipped: some generation after g0 has another sign "
        "(a run may flip and flip back). n/a: the condition has no η (always 0).\n",
        _fmt_table(
            shown_signs,
            {
                "condition": "condition",
                "runs": "runs",
                "sign_changed": "sign changed / runs",
                "sign_flipped": "sign flipped / runs",
            },
        ),
    ]
    for cond, eta_test in eta_tests.items():
        evolved = table[table.condition == cond]
        parts += [
            f"## Evolved eta (condition {cond}, final best of each run)\n",
            f"{eta_test['negative']} of {eta_test['negative'] + eta_test['positive']} runs "
            f"evolved negative (anti-Hebbian) eta; binomial sign test p = {eta_test['p']:.4g}; "
            f"median evolved eta = {eta_test['median_eta']:.4g}.\n",
            _markdown_table(evolved[["seed", "best_eta", "best_decay", "best_fitness"]]),
        ]
        trajectory = trajectories[cond]
        if len(trajectory):
            last = len(trajectory) - 1
            at = sorted({0, last // 4, last // 2, 3 * last // 4, last})
            parts += [
                f"## η trajectory (condition {cond}): median and 25 / 75 percentiles over runs\n",
                _markdown_table(trajectory.iloc[at]),
            ]
    if genes:
        parts += [
            "## Co-evolved rule parameters (final best of each run)\n",
            "Per parameter as for η: the exact two-sided binomial sign test of the final best "
            "values (k = #negative of n = #nonzero), their median, and the runs whose best "
            "value changed sign after the top fitness was first reached.\n",
            _markdown_table(gene_table),
            _markdown_table(
                table.loc[table[RULE_GENE + genes[0]].notna(), ["condition", "seed"]].join(
                    table[[RULE_GENE + g for g in genes]].rename(
                        columns=lambda c: c[len(RULE_GENE) :]
                    )
                )
            ),
        ]
    parts += ["## Figures\n"] + [f"![{p.stem}]({p.name})\n" for p in figures]
    report.write_text("\n".join(parts))

    client = tracking.client_for(uri)
    exp_id = tracking.experiment_id(client, experiment)
    run = tracking.open_run(
        client, exp_id, f"{experiment}/compare", "compare", tags={"report": "compare"}
    )
    tracking.log_files(client, run.info.run_id, [report, *csvs, *figures], "compare")
    metrics = {}
    for r in final_tests.itertuples():
        pair = f"{r.a}_vs_{r.b}"
        metrics |= {
            f"final_fitness.mw_p.{pair}": r.p,
            f"final_fitness.mw_p_bonferroni.{pair}": r.p_bonferroni,
            f"final_fitness.cohens_d.{pair}": r.cohens_d,
        }
    for r in levels.itertuples():
        metrics |= {
            f"generations_to_level.{r.condition}": r.generations_to_level,
            f"convergence_gen_90pct.{r.condition}": r.convergence_gen_90pct,
            f"runs_never_reaching_level.{r.condition}": r.runs_never_reaching,
        }
    for r in signs.itertuples():
        if r.has_eta:
            metrics[f"eta_sign_changed_after_top.{r.condition}"] = r.sign_changed
            metrics[f"eta_sign_flipped_after_top.{r.condition}"] = r.sign_flipped
    for cond, eta_test in eta_tests.items():  # C's names are the published ones
        suffix = "" if cond == "C" else f".{cond}"
        metrics |= {
            f"eta_sign_test_p{suffix}": eta_test["p"],
            f"eta_negative_runs{suffix}": eta_test["negative"],
            f"eta_median{suffix}": eta_test["median_eta"],
        }
    for r in gene_table.itertuples():
        metrics |= {
            f"rule.{r.parameter}.sign_test_p.{r.condition}": r.sign_test_p,
            f"rule.{r.parameter}.negative_runs.{r.condition}": r.negative,
            f"rule.{r.parameter}.median.{r.condition}": r.median,
            f"rule.{r.parameter}.sign_changed_after_top.{r.condition}": r.sign_changed,
        }
    metrics = {k: float(v) for k, v in metrics.items() if v is not None and np.isfinite(v)}
    if metrics:
        tracking.log_step_metrics(client, run.info.run_id, 0, metrics)
    tracking.mark_done(client, run.info.run_id)
    return report


def compare_command(cfg: DictConfig) -> int:
    out = Path(cfg.out) if cfg.out else Path("outputs") / "compare" / cfg.experiment
    report = compare_campaign(cfg.tracking_uri, cfg.experiment, out, cfg.level)
    print(f"wrote {report}")
    return 0
