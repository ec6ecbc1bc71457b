"""``morphoplast analyze sweep=...``: the statistics and figures of spec section 6.

``sweep`` is a sweep directory or the name of one under ``outputs/sweeps``, or a list of
them; ``roles`` names the sweeps the cross-sweep statistics combine (adaptation premium,
OFF->ON retention, dose-response), ``pools`` the developmental and random pools of the
competence comparison. Tables (CSV), ``report.md`` and figures go to ``out`` and to MLflow.
A sweep imported from a published file (``morphoplast sweep import=FILE``) is analysed the
same way; the statistics that need per-episode lists say they are unavailable.
"""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np
import pandas as pd
from omegaconf import DictConfig, OmegaConf

from ..envs.tasks import task_spec
from . import tracking
from .analysis import TASK_STATS, analyze, load_sweep
from .analysis.controls import competence_rates, controls_markdown, plasticity_benefit
from .errors import UsageError
from .parts import read_manifest, read_parts

# per task: (capture ceiling of the reward, lower bound of the top stratum), STATISTICS.md 5
TASK_SCALE = {k: (v["ceiling"], v["top"]) for k, v in TASK_STATS.items()}


def task_scale(task: str) -> dict:
    """For a task without published analysis constants (TASK_STATS): capture ceiling, floor
    and harm scale from its fitness scale (the rewards of fitness 1 and 0, and their
    distance), the top stratum's bound and the strata bounds from the task registry."""
    if task in TASK_STATS:
        return {}
    spec = task_spec(task)
    return {
        "ceiling": spec.fitness.high,
        "floor": spec.fitness.low,
        "top_threshold": spec.strata_bounds[-1],
        "scale": spec.fitness.high - spec.fitness.low,
        "strata_bounds": spec.strata_bounds,
    }


def sweep_dir(name_or_path: str) -> Path:
    path = Path(name_or_path)
    if (path / "_manifest.json").is_file():
        return path
    named = Path("outputs") / "sweeps" / name_or_path
    if (named / "_manifest.json").is_file():
        return named
    raise UsageError(
        f"no sweep {name_or_path!r} (neither a sweep directory nor outputs/sweeps/{name_or_path})"
    )


def analyze_sweeps(
    dirs: dict[str, Path],
    out: Path,
    uri: str,
    experiment: str,
    task: str | None = None,
    roles: dict | None = None,
    pools: dict[str, Path] | None = None,
    n_boot: int = 10_000,
) -> dict[str, float]:
    manifests = {name: read_manifest(d) for name, d in dirs.items()}
    tasks = {m["settings"]["task"] for m in manifests.values()}
    if len(tasks) != 1:
        raise UsageError(f"sweeps of different tasks cannot be analysed together: {tasks}")
    task = task or tasks.pop()
    metrics = {}
    rule_sweeps = {n: d for n, d in dirs.items() if manifests[n]["settings"].get("params")}
    eta_sweeps = {n: d for n, d in dirs.items() if n not in rule_sweeps}
    if eta_sweeps:
        metrics |= _analyze_eta_sweeps(eta_sweeps, manifests, out, task, roles, pools, n_boot)
    for i, (name, d) in enumerate(rule_sweeps.items()):  # grids over named parameters
        nested, append = len(dirs) > 1, bool(eta_sweeps) or i > 0
        metrics |= rule_sweep_analysis(name, d, manifests[name], out, nested, append)
    client = tracking.client_for(uri)
    exp_id = tracking.experiment_id(client, experiment)
    key = "analysis/" + "+".join(f"{n}:{manifests[n]['fingerprint'][:8]}" for n in sorted(dirs))
    run = tracking.open_run(
        client, exp_id, key, "analysis " + " + ".join(sorted(dirs)), tags={"analysis": "true"}
    )
    tracking.log_params(
        client,
        run.info.run_id,
        {
            "sweeps": {n: str(d) for n, d in dirs.items()},
            "roles": roles or {},
            "pools": {k: str(v) for k, v in (pools or {}).items()},
            "task": task,
        },
    )
    tracking.log_step_metrics(client, run.info.run_id, 0, metrics, int(time.time() * 1000))
    artifacts = [p for p in out.rglob("*") if p.is_file()]
    for path in artifacts:
        sub = path.parent.relative_to(out)
        client.log_artifact(run.info.run_id, str(path), None if str(sub) == "." else str(sub))
    tracking.mark_done(client, run.info.run_id)
    print(
        f"analysis of {', '.join(sorted(dirs))}: {len(metrics)} metrics; report {out / 'report.md'}"
    )
    return metrics


def _analyze_eta_sweeps(dirs, manifests, out, task, roles, pools, n_boot) -> dict[str, float]:
    """Spec section 6's statistics of eta x decay sweeps (and the pools and controls)."""
    frames = {name: load_sweep(d, raw=task == "acrobot") for name, d in dirs.items()}
    sources = {}
    for name in dirs:  # the eta sweeps only (rule sweeps are analysed on their own)
        imported = manifests[name]["settings"].get("imported")
        if imported:
            sources[name] = (
                f"the published file(s) {', '.join(imported['files'])} "
                f"({imported['format']}, sha256 {imported['sha256'][:12]}...)"
            )
    pool_frames = {role: read_parts(p) for role, p in (pools or {}).items()}
    roles = dict(roles or {})
    control_sweeps = _names(roles.pop("controls", None))
    paired = {k: v for k, v in pool_frames.items() if k in ("developmental", "random")}
    metrics = analyze(
        frames,
        out,
        pools=paired or None,
        roles=roles or None,
        task=task,
        n_boot=n_boot,
        sources=sources or None,
        **task_scale(task),
    )
    if len(pool_frames) > 2 or control_sweeps:
        metrics |= controls_section(pool_frames, {n: dirs[n] for n in control_sweeps}, out, n_boot)
    return metrics


def rule_sweep_analysis(
    name: str, d: Path, manifest: dict, out: Path, nested: bool, append: bool
) -> dict[str, float]:
    """The per-parameter analysis of a grid over a rule's named parameters (oracle, regret,
    split-half CV, harm, effect sizes, sign tests; ``evaluation.rule_analysis``), into
    ``out`` (``out/<name>`` beside other sweeps), as MLflow metrics ``rule.<name>.*``; its
    summary starts ``out/report.md`` or is appended to it."""
    from ..evaluation.rule_analysis import write_rule_analysis

    settings = manifest["settings"]
    target = out / name if nested else out
    tables = write_rule_analysis(d, target, list(settings["params"]), settings["rule"])
    summary = tables["summary"].iloc[0]
    metrics = {
        f"rule.{name}.{k}": float(v)
        for k, v in summary.items()
        if isinstance(v, int | float | np.number) and np.isfinite(v)
    }
    for r in tables["signs"].itertuples():
        metrics[f"rule.{name}.sign_test_p.{r.parameter}"] = float(r.sign_test_p)
    report = out / "report.md"
    text = (target / "rule_report.md").read_text()
    report.write_text((report.read_text() + "\n" if append else "") + text)
    return metrics


def _names(value) -> list[str]:
    return [] if value is None else [value] if isinstance(value, str) else list(value)


def controls_section(pools: dict, sweeps: dict[str, Path], out: Path, n_boot: int) -> dict:
    """MorphoNAS vs the uniform and matched random-RNN controls (EXTENSIONS.md E4):
    competence rates of ``pools`` and plasticity benefit of ``sweeps`` (roles.controls,
    the MorphoNAS sweep first) with 95% intervals, appended to the report."""
    rates = competence_rates(pools) if len(pools) >= 2 else None
    benefit = None
    if sweeps:
        benefit = plasticity_benefit(
            {n: pd.read_parquet(d) for n, d in sweeps.items()}, n_boot=n_boot
        )
    tables = out / "tables"
    tables.mkdir(parents=True, exist_ok=True)
    metrics = {}
    if rates is not None:
        rates.to_csv(tables / "control_competence.csv", index=False)
        metrics |= {f"controls.{r.pool}.competence": r.rate for r in rates.itertuples()}
    if benefit is not None:
        benefit.to_csv(tables / "control_benefit.csv", index=False)
        metrics |= {
            f"controls.{r.sweep}.{r.subset}.mean_gain": r.mean_gain
            for r in benefit.itertuples()
            if "mean_gain" in benefit.columns and pd.notna(r.mean_gain)
        }
    report = out / "report.md"
    report.write_text(report.read_text() + "\n" + controls_markdown(rates, benefit))
    return metrics


def analyze_command(cfg: DictConfig) -> int:
    names = cfg.sweep if OmegaConf.is_list(cfg.sweep) else [cfg.sweep]
    dirs = {Path(sweep_dir(str(n))).name: sweep_dir(str(n)) for n in names}
    # null in the config (a dict there could not be overridden with roles={...})
    roles = (OmegaConf.to_container(cfg.roles) if cfg.roles is not None else None) or {}
    pools = {
        k: Path(v)
        for k, v in (
            (OmegaConf.to_container(cfg.pools) if cfg.pools is not None else None) or {}
        ).items()
    }
    for role, value in roles.items():
        for name in value if isinstance(value, list) else [value]:
            if name not in dirs:
                raise UsageError(
                    f"roles.{role} names {name!r}, which is not among the sweeps {sorted(dirs)}"
                )
    out = Path(cfg.out) if cfg.out else Path("outputs") / "analysis" / "+".join(sorted(dirs))
    try:
        analyze_sweeps(
            dirs,
            out,
            cfg.tracking_uri,
            cfg.mlflow_experiment,
            roles=roles,
            pools=pools,
            n_boot=int(cfg.get("n_boot", 10_000)),
        )
    except (ValueError, FileNotFoundError) as exc:
        raise UsageError(str(exc)) from None
    return 0
