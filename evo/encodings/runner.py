"""One campaign run of a non-MorphoNAS encoding: settings from the campaign config, the
run itself (same checkpoint path, callbacks and result shape as ``evo/algorithm.run_ga``).
"""

from __future__ import annotations

from dataclasses import asdict, fields
from functools import partial
from pathlib import Path
from typing import Any

from ...envs.tasks import task_spec
from ..algorithm import GASettings, RunResult
from ..conditions import Condition
from ..fitness import FitnessTask
from . import check_encoding
from .direct import DirectSettings, run_direct
from .jobs import job_fitness
from .neat_ga import NeatRunSpec, NeatSettings, load_config, run_neat


def _settings(cls, section: str, values: dict[str, Any] | None):
    values = dict(values or {})
    known = {f.name for f in fields(cls)}
    unknown = sorted(set(values) - known)
    if unknown:
        raise ValueError(f"unknown {section} option(s) {unknown}; known: {sorted(known)}")
    return cls(**values)


def encoding_settings(
    encoding: str, neat: dict | None, direct: dict | None, substrate: tuple[int, int]
) -> dict[str, Any] | None:
    """The encoding's settings as a plain dict (None for MorphoNAS), validated."""
    check_encoding(encoding)
    if encoding in ("neat", "hyperneat"):
        return {"neat": asdict(_settings(NeatSettings, "neat", neat)), "substrate": substrate}
    if encoding == "direct":
        return {"direct": asdict(_settings(DirectSettings, "direct", direct))}
    return None


def check_run(
    encoding: str, settings: dict, task: str, ga: GASettings, condition: Condition
) -> None:
    """Fail before any work: e.g. an invalid neat-python config names its field."""
    if encoding in ("neat", "hyperneat"):
        spec = task_spec(task)
        load_config(
            encoding, NeatSettings(**settings["neat"]), spec.obs_dim, spec.n_actions,
            ga.population, condition,
        )  # fmt: skip


def run_encoded(
    encoding: str,
    settings: dict,
    task: FitnessTask,
    condition: Condition,
    ga: GASettings,
    seed: int,
    executor,
    checkpoint: Path,
    on_generation=None,
) -> RunResult:
    evaluate_many = partial(executor.map, partial(job_fitness, task))
    identity = {"encoding": encoding, "task": task.to_dict(), "condition": asdict(condition)}
    if encoding == "direct":
        return run_direct(
            condition, DirectSettings(**settings["direct"]), ga, seed, evaluate_many,
            checkpoint, on_generation, identity,
        )  # fmt: skip
    spec = task_spec(task.task)
    neat_settings = NeatSettings(**settings["neat"])
    config = load_config(
        encoding, neat_settings, spec.obs_dim, spec.n_actions, ga.population, condition
    )
    if ga.generations < 0:
        raise ValueError("ga.generations must be >= 0")
    run_spec = NeatRunSpec(
        encoding, neat_settings, ga.generations, ga.population, tuple(settings["substrate"])
    )
    return run_neat(config, run_spec, seed, evaluate_many, checkpoint, on_generation, identity)
