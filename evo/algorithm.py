"""The co-evolution GA (spec section 7) as a short loop over a toolbox.

Generation g's randomness comes from ``default_rng(run_seed * 10000 + g)`` (g = 0 draws the
initial population), so a run resumed from the checkpoint of generation g repeats exactly
what an uninterrupted run does. Every generation is checkpointed atomically as JSON.
"""

from __future__ import annotations

import json
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import numpy as np

from ..fileio import atomic_write_text
from .toolbox import individual_from_dict

CHECKPOINT_FORMAT = "morphoplast-ga-checkpoint/1"


@dataclass(frozen=True)
class GASettings:
    population: int = 50
    generations: int = 200  # after the initial one: 201 evaluated generations
    parents_fraction: float = 0.2  # top 20% are parents
    elites: int = 2
    mutation_rate: float = 0.3

    def __post_init__(self) -> None:
        if self.population < 2:
            raise ValueError(f"ga.population must be >= 2, got {self.population}")
        if self.generations < 0:
            raise ValueError(f"ga.generations must be >= 0, got {self.generations}")
        if not 0 <= self.elites < self.population:
            raise ValueError(
                f"ga.elites must be in [0, population) = [0, {self.population}), got {self.elites}"
            )
        if not 0.0 < self.parents_fraction <= 1.0:
            raise ValueError(f"ga.parents_fraction must be in (0, 1], got {self.parents_fraction}")
        if self.n_parents < 2:
            raise ValueError(
                f"ga.parents_fraction x population gives {self.n_parents} parent(s); "
                "crossover needs 2"
            )
        if not 0.0 <= self.mutation_rate <= 1.0:
            raise ValueError(f"ga.mutation_rate must be in [0, 1], got {self.mutation_rate}")

    @property
    def n_parents(self) -> int:
        return max(1, round(self.parents_fraction * self.population))


def generation_rng(run_seed: int, generation: int) -> np.random.Generator:
    return np.random.default_rng(run_seed * 10000 + generation)


def breed(population, toolbox, rng: np.random.Generator, settings: GASettings) -> list:
    """Top parents, elites copied unchanged, the rest children of two distinct parents,
    mutated with probability ``mutation_rate``."""
    parents = toolbox.select(population, settings.n_parents)
    offspring = [toolbox.clone(ind) for ind in parents[: settings.elites]]
    while len(offspring) < settings.population:
        i, j = rng.choice(len(parents), size=2, replace=False)
        child = toolbox.mate(parents[i], parents[j], rng)
        if rng.random() < settings.mutation_rate:
            child = toolbox.mutate(child, rng)
        offspring.append(child)
    return offspring


EvaluateMany = Callable[[list[dict[str, Any]]], list[dict[str, Any]]]


def evaluate_population(population, evaluate_many: EvaluateMany, cache: dict) -> int:
    """Give every individual its fitness; only genomes not in ``cache`` are evaluated, all
    in one batch. Returns how many were evaluated."""
    keys = [ind.key() for ind in population]
    todo = {}
    for ind, key in zip(population, keys, strict=True):
        if key not in cache and key not in todo:
            todo[key] = ind.to_dict()
    if todo:
        for key, result in zip(todo, evaluate_many(list(todo.values())), strict=True):
            cache[key] = result
    for ind, key in zip(population, keys, strict=True):
        ind.fitness.values = (cache[key]["fitness"],)
        ind.result = cache[key]
    return len(todo)


def generation_stats(generation: int, population, n_evaluated: int, seconds: float) -> dict:
    fitness = np.array([ind.fitness.values[0] for ind in population])
    eta = np.array([ind.eta for ind in population])
    decay = np.array([ind.decay for ind in population])
    best = population[int(np.argmax(fitness))]  # first of the best
    return {
        "generation": generation,
        "best_fitness": float(fitness.max()),
        "mean_fitness": float(fitness.mean()),
        "median_fitness": float(np.median(fitness)),
        "std_fitness": float(fitness.std()),
        "viable": int(sum(ind.result["evaluated"] for ind in population)),
        "best_eta": best.eta,
        "best_decay": best.decay,
        "mean_eta": float(eta.mean()),
        "std_eta": float(eta.std()),
        "mean_decay": float(decay.mean()),
        "std_decay": float(decay.std()),
        "best_reward": float(best.result["mean_reward"] if best.result["evaluated"] else "nan"),
        "best_neurons": int(best.result["n_neurons"]),
        "best_edges": int(best.result["n_edges"]),
        "evaluations": n_evaluated,
        "eval_seconds": seconds,
    }


# -- checkpoints --------------------------------------------------------------------------
def save_checkpoint(
    path: Path,
    run_seed: int,
    settings: GASettings,
    generation: int,
    population,
    history: list[dict],
    cache: dict,
) -> None:
    """Atomic JSON checkpoint: written beside, then renamed over the old one."""
    data = {
        "format": CHECKPOINT_FORMAT,
        "run_seed": run_seed,
        "settings": asdict(settings),
        "generation": generation,
        "population": [ind.to_dict() | {"fitness": ind.fitness.values[0]} for ind in population],
        "history": history,
        "cache": cache,
    }
    atomic_write_text(path, json.dumps(data))


def load_checkpoint(path: Path, run_seed: int, settings: GASettings) -> dict | None:
    """The checkpoint at ``path``, or None; refuses one written by a different run."""
    if not path.is_file():
        return None
    try:
        data = json.loads(path.read_text())
    except json.JSONDecodeError as exc:
        raise ValueError(
            f"checkpoint {path} is not valid JSON ({exc}); move it away to restart this run"
        ) from None
    if data.get("format") != CHECKPOINT_FORMAT:
        raise ValueError(f"{path} is not a {CHECKPOINT_FORMAT} file")
    if data["run_seed"] != run_seed or data["settings"] != asdict(settings):
        raise ValueError(
            f"checkpoint {path} belongs to another run (seed {data['run_seed']}, "
            f"settings {data['settings']}); use another output directory"
        )
    return data


@dataclass
class RunResult:
    population: list
    history: list[dict]
    best: Any


def run_ga(
    toolbox,
    settings: GASettings,
    run_seed: int,
    evaluate_many: EvaluateMany,
    checkpoint: Path,
    on_generation: Callable[[dict, list], None] | None = None,
) -> RunResult:
    """Evolve, checkpointing every generation; resumes from ``checkpoint`` if it exists."""
    state = load_checkpoint(checkpoint, run_seed, settings)
    if state is None:
        history: list[dict] = []
        cache: dict = {}
        population = None
        start = 0
    else:
        history, cache = state["history"], state["cache"]
        population = [individual_from_dict(d) for d in state["population"]]
        evaluate_population(population, evaluate_many, cache)  # all cached: restores results
        start = state["generation"] + 1
    for generation in range(start, settings.generations + 1):
        rng = generation_rng(run_seed, generation)
        if population is None:
            population = toolbox.population(rng, settings.population)
        else:
            population = breed(population, toolbox, rng, settings)
        t0 = time.perf_counter()
        n_evaluated = evaluate_population(population, evaluate_many, cache)
        stats = generation_stats(generation, population, n_evaluated, time.perf_counter() - t0)
        history.append(stats)
        save_checkpoint(checkpoint, run_seed, settings, generation, population, history, cache)
        if on_generation is not None:
            on_generation(stats, population)
    best = toolbox.select(population, 1)[0]
    return RunResult(population, history, best)
