"""``morphoplast compare experiment=NAME``: a campaign's conditions side by side.

Reads every finished (condition, seed) run of the MLflow experiment and writes a Markdown
report with PNG figures (also logged to MLflow as the experiment's ``compare`` run), with
the statistics of spec section 7: final fitness per condition with Mann-Whitney U tests,
generations to reach a fitness level, convergence curves (median and IQR over seeds), the
evolved eta per run with a binomial sign test, best and population-mean eta trajectories,
and the final bests' neuron and connection counts with tests.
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
        curves[key] = {}
        for metric in CURVES:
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
    hit = np.flatnonzero(curve >= level)
    return float(hit[0]) if hit.size else np.nan


def _stack(curves: dict, keys, metric: str) -> np.ndarray:
    arrays = [curves[k][metric] for k in keys]
    if not arrays:
        return np.zeros((0, 0))
    n = max(a.size for a in arrays)
    return np.array([np.pad(a, (0, n - a.size), constant_values=np.nan) for a in arrays])


def mann_whitney(table: pd.DataFrame, column: str) -> list[dict]:
    out = []
    groups = {c: g[column].dropna().to_numpy() for c, g in table.groupby("condition")}
    for a, b in combinations(sorted(groups), 2):
        x, y = groups[a], groups[b]
        if not (x.size and y.size):
            u = p = np.nan
        elif np.unique(np.concatenate([x, y])).size == 1:  # all equal: no difference at all
            u, p = x.size * y.size / 2, 1.0
        else:
            res = stats.mannwhitneyu(x, y, alternative="two-sided")
            u, p = float(res.statistic), float(res.pvalue)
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
            generations_to_level_median=("generations_to_level", "median"),
            reached_level=("generations_to_level", lambda s: int(s.notna().sum())),
            neurons_median=("best_neurons", "median"),
            edges_median=("best_edges", "median"),
        )
        .reset_index()
    )
    tests = pd.DataFrame(
        [
            t
            for col in ("best_fitness", "generations_to_level", "best_neurons", "best_edges")
            for t in mann_whitney(table, col)
        ]
    )
    evolved = table[table.condition == "C"]
    eta_test = sign_test(evolved["best_eta"].to_numpy()) if not evolved.empty else None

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

    if not evolved.empty:
        fig, axes = plt.subplots(1, 2, figsize=(11, 4))
        keys = by_condition["C"]
        for ax, metric, title in (
            (axes[0], "best_eta", "best individual's eta"),
            (axes[1], "mean_eta", "population mean eta"),
        ):
            band_plot(ax, {"C": _stack(curves, keys, metric)}, "eta", title)
            ax.axhline(0.0, color="red", ls="--", lw=0.8)
        fig.tight_layout()
        figures.append(out / "eta_trajectories.png")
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
    report = out / "report.md"
    parts = [
        f"# Campaign `{experiment}`\n",
        f"{len(table)} finished runs; conditions {', '.join(conditions)}; "
        f"generations per run: {sorted(table.generations.unique().tolist())}.\n",
        "## Final fitness, time to reach the level, final best size\n",
        f"Level for *generations to reach*: best fitness >= {level}.\n",
        _markdown_table(summary),
        "## Mann-Whitney U tests (two-sided)\n",
        _markdown_table(tests),
    ]
    if eta_test:
        parts += [
            "## Evolved eta (condition C, final best of each run)\n",
            f"{eta_test['negative']} of {eta_test['negative'] + eta_test['positive']} runs "
            f"evolved negative (anti-Hebbian) eta; binomial sign test p = {eta_test['p']:.4g}; "
            f"median evolved eta = {eta_test['median_eta']:.4g}.\n",
            _markdown_table(evolved[["seed", "best_eta", "best_decay", "best_fitness"]]),
        ]
    parts += ["## Figures\n"] + [f"![{p.stem}]({p.name})\n" for p in figures]
    report.write_text("\n".join(parts))

    client = tracking.client_for(uri)
    exp_id = tracking.experiment_id(client, experiment)
    run = tracking.open_run(
        client, exp_id, f"{experiment}/compare", "compare", tags={"report": "compare"}
    )
    tracking.log_files(
        client, run.info.run_id, [report, out / "runs.csv", out / "tests.csv", *figures], "compare"
    )
    if eta_test:
        tracking.log_step_metrics(
            client,
            run.info.run_id,
            0,
            {"eta_sign_test_p": eta_test["p"], "eta_negative_runs": eta_test["negative"]},
        )
    tracking.mark_done(client, run.info.run_id)
    return report


def compare_command(cfg: DictConfig) -> int:
    out = Path(cfg.out) if cfg.out else Path("outputs") / "compare" / cfg.experiment
    report = compare_campaign(cfg.tracking_uri, cfg.experiment, out, cfg.level)
    print(f"wrote {report}")
    return 0
