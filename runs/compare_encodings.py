"""Compare campaigns across encodings (EXTENSIONS.md E3; issue 13): MorphoNAS, NEAT,
HyperNEAT and direct, each condition side by side.

``compare_encodings(uri, experiments, out)`` reads the finished runs of the given MLflow
experiments (one campaign per encoding, e.g. ``cartpole_10x10``, ``cartpole_neat``,
``cartpole_hyperneat``, ``cartpole_direct``; each run's encoding is its ``encoding`` tag,
``morphonas`` when absent) and writes a Markdown report with CSVs:

* final fitness (last generation's best) per encoding x condition, and per condition a
  two-sided Mann-Whitney U for every pair of encodings (scipy defaults), Bonferroni over
  that condition's pairs, Cohen's d with population SDs (as ``compare``);
* evaluations to reach a fitness level: per run the cumulative number of fitness
  evaluations (the ``evaluations`` metric; cache hits are free, as in the MorphoNAS GA)
  up to the first generation whose best fitness reaches the level, -1 if never; per
  encoding x condition its median over the runs that reach it and how many never do;
  plus the ``compare`` rule on generations (median curve);
* the final bests' neuron and edge counts (medians, IQR);
* evolved eta (condition C): median, sign test (``compare.sign_test``).

Command line: ``morphoplast compare_encodings experiments=[cartpole_10x10,cartpole_neat,...]
[out=DIR] [level=L] [tracking_uri=URI]``.
"""

from __future__ import annotations

from itertools import combinations
from pathlib import Path

import numpy as np
import pandas as pd
from omegaconf import DictConfig

from . import tracking
from .compare import (
    _markdown_table,
    _mw,
    cohens_d_population,
    generations_to_level,
    load_campaign,
    sign_test,
)
from .errors import UsageError


def load_encodings(uri: str, experiments: list[str]) -> tuple[pd.DataFrame, dict]:
    """One row per finished run of every experiment, with ``experiment``, ``encoding`` and
    the run's cumulative-evaluations curve."""
    client = tracking.client_for(uri)
    tables, curves = [], {}
    for experiment in experiments:
        table, exp_curves = load_campaign(uri, experiment)
        encodings, evaluations = [], []
        for row in table.itertuples():
            run = client.get_run(row.run_id)
            encodings.append(run.data.tags.get("encoding", "morphonas"))
            history = sorted(
                client.get_metric_history(row.run_id, "evaluations"), key=lambda m: m.step
            )
            key = (experiment, row.key)
            curves[key] = exp_curves[row.key] | {
                "cumulative_evaluations": np.cumsum([m.value for m in history])
            }
            evaluations.append(key)
        table = table.assign(experiment=experiment, encoding=encodings, curve=evaluations)
        tables.append(table)
    return pd.concat(tables, ignore_index=True), curves


def evaluations_to_reach(fitness: np.ndarray, evaluations: np.ndarray, level: float) -> float:
    """Cumulative evaluations up to the first generation with best fitness >= level; -1 if
    never (or if the run logged no evaluation counts)."""
    hit = np.flatnonzero(np.asarray(fitness, dtype=np.float64) >= level)
    if not hit.size or hit[0] >= len(evaluations):
        return -1.0
    return float(evaluations[hit[0]])


def encoding_tests(table: pd.DataFrame, column: str = "best_fitness") -> pd.DataFrame:
    rows = []
    for condition, group in table.groupby("condition"):
        by_enc = {e: g[column].dropna().to_numpy() for e, g in group.groupby("encoding")}
        pairs = list(combinations(sorted(by_enc), 2))
        for a, b in pairs:
            x, y = by_enc[a], by_enc[b]
            u, p = _mw(x, y)
            rows.append({
                "condition": condition, "metric": column, "a": a, "b": b, "n_a": x.size,
                "n_b": y.size, "U": u, "p": p,
                "p_bonferroni": min(1.0, p * len(pairs)) if np.isfinite(p) else np.nan,
                "cohens_d": cohens_d_population(x, y),
                "median_a": float(np.median(x)) if x.size else np.nan,
                "median_b": float(np.median(y)) if y.size else np.nan,
            })  # fmt: skip
    return pd.DataFrame(rows)


def summary_table(table: pd.DataFrame, curves: dict, level: float) -> pd.DataFrame:
    rows = []
    for (encoding, condition), g in table.groupby(["encoding", "condition"]):
        reach = np.array([
            evaluations_to_reach(curves[k]["best_fitness"], curves[k]["cumulative_evaluations"],
                                 level)
            for k in g["curve"]
        ])  # fmt: skip
        reached = reach[reach >= 0]
        rows.append({
            "encoding": encoding, "condition": condition, "runs": len(g),
            "final_fitness_median": g.best_fitness.median(),
            "final_fitness_q25": g.best_fitness.quantile(0.25),
            "final_fitness_q75": g.best_fitness.quantile(0.75),
            "evaluations_to_level_median": float(np.median(reached)) if reached.size else -1.0,
            "runs_never_reaching": int((reach < 0).sum()),
            "generations_to_level": generations_to_level(
                [curves[k]["best_fitness"] for k in g["curve"]], level),
            "neurons_median": g.best_neurons.median(),
            "neurons_q25": g.best_neurons.quantile(0.25),
            "neurons_q75": g.best_neurons.quantile(0.75),
            "edges_median": g.best_edges.median(),
            "edges_q25": g.best_edges.quantile(0.25),
            "edges_q75": g.best_edges.quantile(0.75),
        })  # fmt: skip
    return pd.DataFrame(rows)


def eta_table(table: pd.DataFrame) -> pd.DataFrame:
    rows = []
    for encoding, g in table[table.condition == "C"].groupby("encoding"):
        t = sign_test(g["best_eta"].to_numpy(dtype=np.float64))
        rows.append({"encoding": encoding} | t | {"median_decay": g.best_decay.median()})
    return pd.DataFrame(rows)


def compare_encodings(uri: str, experiments: list[str], out: Path, level: float = 0.75) -> Path:
    table, curves = load_encodings(uri, experiments)
    out.mkdir(parents=True, exist_ok=True)
    summary = summary_table(table, curves, level)
    tests = pd.concat(
        [encoding_tests(table, c) for c in ("best_fitness", "best_neurons", "best_edges")],
        ignore_index=True,
    )
    etas = eta_table(table)
    table.drop(columns=["curve"]).to_csv(out / "runs.csv", index=False)
    summary.to_csv(out / "summary.csv", index=False)
    tests.to_csv(out / "tests.csv", index=False)
    etas.to_csv(out / "evolved_eta.csv", index=False)
    fitness_tests = tests[tests.metric == "best_fitness"]
    size_tests = tests[tests.metric != "best_fitness"]
    parts = [
        "# Encodings compared\n",
        f"Experiments: {', '.join(f'`{e}`' for e in experiments)}; {len(table)} finished "
        f"runs; encodings {', '.join(sorted(table.encoding.unique()))}; conditions "
        f"{', '.join(sorted(table.condition.unique()))}.\n",
        "## Final fitness, evaluations to reach the level, final best size\n",
        f"Level {level}: evaluations to level = cumulative fitness evaluations up to a run's "
        "first generation with best fitness >= level (median over the runs that reach it; "
        "`runs_never_reaching` counts the others); generations to level = the first g with "
        "median-over-runs best fitness >= level (-1: never).\n",
        _markdown_table(summary),
        "## Final fitness: Mann-Whitney U per pair of encodings within each condition\n",
        "Two-sided (scipy defaults); Bonferroni over the condition's pairs; Cohen's d with "
        "population SDs (a - b).\n",
        _markdown_table(fitness_tests),
        "## Final best size: Mann-Whitney U (uncorrected)\n",
        _markdown_table(size_tests[["condition", "metric", "a", "b", "U", "p", "median_a",
                                    "median_b"]] if len(size_tests) else size_tests),
        "## Evolved eta (condition C, final best of each run)\n",
        _markdown_table(etas),
    ]  # fmt: skip
    report = out / "report.md"
    report.write_text("\n".join(parts))
    return report


def compare_encodings_command(cfg: DictConfig) -> int:
    experiments = [str(e) for e in cfg.experiments]
    if not experiments:
        raise UsageError("experiments must list at least one campaign (MLflow experiment)")
    out = Path(cfg.out) if cfg.out else Path("outputs") / "compare" / "encodings"
    report = compare_encodings(cfg.tracking_uri, experiments, out, cfg.level)
    print(f"wrote {report}")
    return 0
