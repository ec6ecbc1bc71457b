"""``morphoplast campaign``: a GA campaign, every condition x every seed, into MLflow.

Each (condition, seed) run checkpoints every generation under ``out/``; killing the
command at any moment and running it again continues each run from its last checkpoint,
re-logs exactly the MLflow metrics that are missing, and skips runs already finished.
With ``compare=true`` the campaign ends with the ``compare`` report.
"""

from __future__ import annotations

import csv
import json
import time
from dataclasses import asdict, dataclass
from functools import partial
from pathlib import Path
from typing import Any

from omegaconf import DictConfig, OmegaConf

from ..envs.tasks import task_spec
from ..evaluation.evaluator import backend_identity
from ..evo.algorithm import GASettings, run_ga
from ..evo.conditions import Condition, make_condition
from ..evo.executors import EXECUTORS, make_executor
from ..evo.fitness import FitnessTask, individual_fitness
from ..evo.toolbox import GenomeShape, Operators, make_toolbox
from ..plasticity.rules import get_rule
from . import tracking
from .errors import UsageError
from .progress import CampaignProgress


@dataclass(frozen=True)
class RunSpec:
    """Everything one GA run depends on (its identity in MLflow and on disk)."""

    campaign: str
    condition: Condition
    seed: int
    task: FitnessTask
    shape: GenomeShape
    ga: GASettings
    operators: Operators
    encoding: str = "morphonas"  # EXTENSIONS.md E3: morphonas | neat | hyperneat | direct
    encoding_settings: dict | None = None  # evo/encodings/runner.encoding_settings

    @property
    def key(self) -> str:
        """The MLflow run's identity (a resume finds the run by it); runs on the opt-in fast
        backend are other runs than the exact ones, never resumed as each other."""
        key = f"{self.campaign}/{self.condition.name}/{self.seed}"
        return key if self.task.backend == "compiled" else f"{key}/{self.task.backend}"

    @property
    def name(self) -> str:
        return f"{self.condition.name}-{self.seed}"

    def params(self) -> dict[str, Any]:
        flat = {
            "condition": self.condition.name,
            "task": self.task.task,
            "seed": self.seed,
            "variant": self.task.variant,
            "switch_step": self.task.switch_step,
            "episode_seeds": f"{self.task.seeds[0]}..{self.task.seeds[-1]}",
            "rule": self.task.rule,
            "grid": f"{self.shape.size_x}x{self.shape.size_y}",
            "growth_steps": self.shape.max_growth_steps,
        }
        flat |= {f"ga.{k}": v for k, v in asdict(self.ga).items()}
        flat |= {f"operators.{k}": v for k, v in asdict(self.operators).items()}
        flat |= {f"plasticity.{k}": v for k, v in asdict(self.condition).items() if k != "name"}
        flat["encoding"] = self.encoding
        # nothing for the exact backend: the checkpoints' context of earlier runs stays
        # theirs; the fast one's revision: a fast run's checkpoint refuses another revision
        flat |= backend_identity(self.task.backend)
        for section, values in (self.encoding_settings or {}).items():
            if isinstance(values, dict):
                flat |= {f"{section}.{k}": v for k, v in values.items()}
            else:
                flat[section] = values
        return flat


def campaign_specs(cfg: DictConfig) -> list[RunSpec]:
    """Validate the whole config and build every run's spec before anything runs."""
    try:
        task = task_spec(cfg.task.name)
        conditions = [str(c) for c in cfg.conditions]
        if not conditions:
            raise ValueError("conditions must list at least one of A, B, C, D")
        seeds = [int(s) for s in cfg.seeds]
        if not seeds:
            raise ValueError("seeds must list at least one run seed")
        if cfg.executor.kind not in EXECUTORS:
            raise ValueError(f"unknown executor {cfg.executor.kind!r}; use {', '.join(EXECUTORS)}")
        overrides = OmegaConf.to_container(cfg.plasticity) or {}
        fitness = FitnessTask(
            task.name,
            tuple(int(s) for s in cfg.task.episode_seeds),
            cfg.task.variant,
            cfg.task.switch_step,
            cfg.task.rule,
            cfg.get("backend", "compiled"),
        )
        fitness.episodes()  # unknown variant / rule / bad seeds fail here
        # the initial genomes' integer genes, by the genome's own rules and the
        # development limits every individual is grown under
        from ..development.genome import check_integer_gene
        from ..development.grow import DEFAULT_LIMITS

        genes = {}
        for key, gene in (
            ("size_x", "size_x"),
            ("size_y", "size_y"),
            ("growth_steps", "max_growth_steps"),
            ("morphogens", "num_morphogens"),
        ):
            try:
                genes[gene] = check_integer_gene(gene, cfg.task[key])
            except ValueError as exc:
                raise ValueError(f"task.{key}: {exc}") from None
        try:
            DEFAULT_LIMITS.check_shape(genes["size_x"], genes["size_y"], genes["max_growth_steps"])
        except ValueError as exc:
            raise ValueError(f"task.size_x / size_y / growth_steps: {exc}") from None
        shape = GenomeShape(
            genes["size_x"], genes["size_y"], genes["max_growth_steps"], genes["num_morphogens"]
        )
        ga = GASettings(**OmegaConf.to_container(cfg.ga))
        ops = Operators(**OmegaConf.to_container(cfg.operators))
        from ..evo.encodings.runner import check_run, encoding_settings

        encoding = str(cfg.get("encoding", "morphonas"))
        if encoding != "morphonas" and get_rule(fitness.rule).needs_dominant:
            raise ValueError(
                f"rule {fitness.rule!r} reads each neuron's dominant morphogen, which only "
                f"MorphoNAS development has; encoding={encoding} cannot run it"
            )
        enc_settings = encoding_settings(
            encoding,
            OmegaConf.to_container(cfg.neat) if "neat" in cfg else None,
            OmegaConf.to_container(cfg.direct) if "direct" in cfg else None,
            (genes["size_x"], genes["size_y"]),
        )
        specs = []
        for name in conditions:
            condition = make_condition(name, task.name, **overrides.get(name, {}))
            decays = (condition.decay, *condition.decay_range)
            if not all(0.0 <= d <= 1.0 for d in decays):  # also NaN
                raise ValueError(
                    f"plasticity.{name}: decay (lambda) and decay_range must lie in [0, 1], "
                    f"the rule's domain; got decay {condition.decay}, "
                    f"decay_range {list(condition.decay_range)}"
                )
            if condition.rule_genes:
                check_rule_genes(condition, fitness.rule, encoding)
            if enc_settings is not None:
                check_run(encoding, enc_settings, task.name, ga, condition)
            specs += [
                RunSpec(cfg.name, condition, seed, fitness, shape, ga, ops, encoding, enc_settings)
                for seed in seeds
            ]
    except (ValueError, TypeError) as exc:
        raise UsageError(str(exc)) from None
    if len({s.key for s in specs}) != len(specs):
        raise UsageError("conditions and seeds must not repeat")
    return specs


def check_rule_genes(condition: Condition, rule: str, encoding: str) -> None:
    """Condition D's genes must be parameters of the campaign's rule, valid at both ends of
    their ranges (so no individual can be refused mid-run)."""
    from ..plasticity.rules import rule_values

    if encoding != "morphonas":
        raise ValueError(f"condition {condition.name} (rule genes) runs with encoding=morphonas")
    names = condition.rule_gene_names
    for end in (1, 2):
        try:
            rule_values(rule, {g[0]: g[end] for g in condition.rule_genes}, 1)
        except ValueError as exc:
            raise ValueError(f"plasticity.{condition.name}.genes {list(names)}: {exc}") from None


def write_artifacts(spec: RunSpec, result, directory: Path) -> list[Path]:
    """Final best genome (with eta/lambda), final population, generation table, figure."""
    from .figures import convergence_figure

    directory.mkdir(parents=True, exist_ok=True)
    best = directory / "best_genome.json"
    best.write_text(
        json.dumps(
            result.best.to_dict()
            | {"fitness": result.best.fitness.values[0], **result.best.result},
            indent=2,
        )
        + "\n"
    )
    population = directory / "final_population.json"
    population.write_text(
        json.dumps(
            [
                ind.to_dict() | {"fitness": ind.fitness.values[0], **ind.result}
                for ind in result.population
            ]
        )
        + "\n"
    )
    table = directory / "generations.csv"
    with table.open("w", newline="") as fh:
        writer = csv.DictWriter(fh, fieldnames=list(result.history[0]))
        writer.writeheader()
        writer.writerows(result.history)
    figure = directory / "convergence.png"
    convergence_figure(result.history, f"{spec.campaign} {spec.name}", figure)
    return [best, population, table, figure]


def run_one(
    spec: RunSpec, executor, client, exp_id: str, out: Path, progress: CampaignProgress
) -> None:
    run = tracking.find_run(client, exp_id, spec.key)
    if tracking.is_done(run):
        progress.skip(spec.name)
        return
    run = tracking.open_run(
        client,
        exp_id,
        spec.key,
        spec.name,
        tags={"condition": spec.condition.name, "seed": str(spec.seed), "encoding": spec.encoding},
    )
    run_id = run.info.run_id
    tracking.log_params(client, run_id, spec.params())
    logged = tracking.logged_steps(client, run_id, "best_fitness")
    evaluate_many = partial(executor.map, partial(individual_fitness, spec.task))
    toolbox = make_toolbox(spec.condition, spec.shape, spec.operators)
    directory = out / spec.condition.name / str(spec.seed)
    progress.start_run(spec.name, spec.ga.generations)

    def on_generation(stats: dict, population) -> None:
        # Log what MLflow lacks (a resumed run may lack the last generation before a kill).
        step = stats["generation"]
        if step not in logged:
            tracking.log_step_metrics(client, run_id, step, stats, int(time.time() * 1000))
            logged.add(step)
        progress.generation(stats)

    if spec.encoding == "morphonas":
        result = run_ga(
            toolbox, spec.ga, spec.seed, evaluate_many, directory / "checkpoint.json",
            on_generation, context=spec.params(),
        )  # fmt: skip
    else:
        from ..evo.encodings.runner import run_encoded

        result = run_encoded(
            spec.encoding, spec.encoding_settings, spec.task, spec.condition, spec.ga,
            spec.seed, executor, directory / "checkpoint.json", on_generation,
        )  # fmt: skip
    for stats in result.history:  # generations finished before a kill, not yet logged
        if stats["generation"] not in logged:
            tracking.log_step_metrics(
                client, run_id, stats["generation"], stats, int(time.time() * 1000)
            )
    tracking.log_files(client, run_id, write_artifacts(spec, result, directory / "artifacts"))
    tracking.mark_done(client, run_id)
    progress.end_run(result.history[-1])


def campaign_place(cfg: DictConfig) -> tuple[str, Path]:
    """(MLflow experiment, output directory) of the campaign. Runs on the opt-in fast
    backend go to their own, ``NAME-fast`` and ``OUT/fast``: their checkpoints, artifacts,
    MLflow runs and compare report never meet the exact campaign's."""
    backend = cfg.get("backend", "compiled")
    if backend == "compiled":
        return cfg.name, Path(cfg.out)
    return f"{cfg.name}-{backend}", Path(cfg.out) / backend


def campaign_command(cfg: DictConfig) -> int:
    specs = campaign_specs(cfg)
    experiment, out = campaign_place(cfg)
    client = tracking.client_for(cfg.tracking_uri)
    exp_id = tracking.experiment_id(client, experiment, cfg.artifact_root)
    executor = make_executor(cfg.executor.kind, cfg.executor.workers, cfg.executor.address)
    try:
        with CampaignProgress(len(specs), cfg.ga.population, enabled=cfg.progress) as progress:
            for spec in specs:
                run_one(spec, executor, client, exp_id, out, progress)
    finally:
        executor.close()
    if cfg.compare:
        from .compare import compare_campaign

        report = compare_campaign(
            cfg.tracking_uri, experiment, out / "compare", level=cfg.compare_level
        )
        print(f"compare report: {report}")
    return 0
