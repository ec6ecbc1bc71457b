"""The co-evolution GA (spec section 7, GA_EXACT.md) as a short loop over a toolbox.

Draw for draw the published loop: the initial population comes from
``default_rng(run_seed)``; generation g + 1 is bred from ``default_rng(run_seed * 10000 +
g)`` out of the evaluated generation g, ranked by :func:`.ranking.rank` (the published
tie order by default). Nothing else draws from those generators, so a run resumed from
the checkpoint of generation g repeats exactly what an uninterrupted run does. Every
generation is checkpointed atomically as JSON.
"""

from __future__ import annotations

import json
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import numpy as np

from ..fileio import load_json_checkpoint, save_json_checkpoint
from .ranking import TIES, rank
from .toolbox import individual_from_dict

CHECKPOINT_FORMAT = "morphoplast-ga-checkpoint/2"
TIE_STREAM = 0x7135  # spawn key of ties=random's generator, apart from the breeding draws


@dataclass(frozen=True)
class GASettings:
    population: int = 50
    generations: int = 200  # after the initial one: 201 evaluated generations
    parents_fraction: float = 0.2  # top 20% are parents
    elites: int = 2
    mutation_rate: float = 0.3
    ties: str = "reference"  # reference | stable | random (see ranking.py)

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
        if self.ties not in TIES:
            raise ValueError(f"ga.ties must be one of {', '.join(TIES)}, got {self.ties!r}")

    @property
    def n_parents(self) -> int:
        return max(1, round(self.parents_fraction * self.population))


def initial_rng(run_seed: int) -> np.random.Generator:
    """Draws the initial population only."""
    return np.random.default_rng(run_seed)


def breeding_rng(run_seed: int, generation: int) -> np.random.Generator:
    """Breeds generation ``generation + 1`` from the evaluated ``generation``."""
    return np.random.default_rng(run_seed * 10000 + generation)


def tie_rng(run_seed: int, generation: int) -> np.random.Generator:
    """ties=random's own generator: it leaves the breeding draws as they are."""
    return np.random.default_rng([run_seed, generation, TIE_STREAM])


def fitnesses(population) -> np.ndarray:
    return np.array([ind.fitness.values[0] for ind in population], dtype=np.float64)


def breed(population, order, toolbox, rng: np.random.Generator, settings: GASettings) -> list:
    """The next generation from one ranked (``order``: best first) and evaluated: the top
    ``n_parents`` are parents, the first ``elites`` of them are copied unchanged, the rest
    are children of two distinct parents, mutated with probability ``mutation_rate``."""
    parents = [population[i] for i in order[: settings.n_parents]]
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
    """Give every individual its fitness through the reference's cache (GA_EXACT.md 5).

    All individuals are looked up first (elites too); each miss takes its own genome's
    result and stores it under its cache key, in population order. Fitness is a pure
    function of the individual, so this changes nothing except where two different
    individuals share a key (float32-equal float genes, plasticity genes equal to 8
    decimals): then a later generation's look-up gets the value stored last, as in the
    published runs. Misses are evaluated in one batch, each distinct individual once.
    Returns how many were evaluated."""
    keys = [ind.cache_key() for ind in population]
    hits = [cache.get(key) for key in keys]
    todo: dict[str, dict] = {}
    for ind, hit in zip(population, hits, strict=True):
        if hit is None:
            todo.setdefault(ind.key(), ind.to_dict())
    results = dict(zip(todo, evaluate_many(list(todo.values())), strict=True)) if todo else {}
    for ind, key, hit in zip(population, keys, hits, strict=True):
        if hit is None:
            hit = cache[key] = results[ind.key()]
        ind.fitness.values = (hit["fitness"],)
        ind.result = hit
    return len(todo)


def generation_record(
    generation: int,
    results: list[dict],
    etas: list[float],
    decays: list[float],
    n_evaluated: int,
    seconds: float,
    **extra: Any,
) -> dict:
    """The published per-generation record (GA_EXACT.md section 8) and a few extras, from
    the population's results and plasticity genes in population order; the best is the
    first of the best. Every encoding's GA records its generations with it, so
    ``compare`` reads them alike."""
    fitness = np.array([r["fitness"] for r in results], dtype=np.float64)
    b = int(np.argmax(fitness))
    best = results[b]
    eta, decay = np.array(etas, dtype=np.float64), np.array(decays, dtype=np.float64)
    return {
        "generation": generation,
        "best_fitness": float(fitness[b]),
        "mean_fitness": float(np.mean(fitness)),
        "median_fitness": float(np.median(fitness)),
        "std_fitness": float(np.std(fitness)),
        "viable": int(np.count_nonzero(fitness > 0)),
        "best_eta": float(eta[b]),
        "best_decay": float(decay[b]),
        "mean_eta": float(np.mean(eta)),
        "std_eta": float(np.std(eta)),
        "mean_decay": float(np.mean(decay)),
        "std_decay": float(np.std(decay)),
        "best_reward": float(best["mean_reward"] if best["evaluated"] else "nan"),
        "best_neurons": int(best["n_neurons"]),
        "best_edges": int(best["n_edges"]),
        "evaluations": n_evaluated,
        "eval_seconds": seconds,
        **extra,
    }


def generation_stats(generation: int, population, n_evaluated: int, seconds: float) -> dict:
    """:func:`generation_record` of an evaluated MorphoNAS population (condition D: with
    ``best_rule.X``, ``mean_rule.X`` and ``std_rule.X`` for each co-evolved parameter X)."""
    results = [ind.result for ind in population]
    return generation_record(
        generation,
        results,
        [ind.eta for ind in population],
        [ind.decay for ind in population],
        n_evaluated,
        seconds,
        **rule_gene_stats(results, [ind.params for ind in population]),
    )


def rule_gene_stats(results: list[dict], params: list[dict]) -> dict[str, float]:
    """The best individual's value (first of the best), the mean and the SD of each
    co-evolved rule parameter (none outside condition D)."""
    if not params or not params[0]:
        return {}
    b = int(np.argmax([r["fitness"] for r in results]))
    stats = {}
    for name in params[0]:
        values = np.array([p[name] for p in params], dtype=np.float64)
        stats[f"best_rule.{name}"] = float(values[b])
        stats[f"mean_rule.{name}"] = float(np.mean(values))
        stats[f"std_rule.{name}"] = float(np.std(values))
    return stats


# -- checkpoints --------------------------------------------------------------------------
def _identity(run_seed: int, settings: GASettings, context: dict | None = None) -> dict:
    identity = {"run_seed": run_seed, "settings": asdict(settings)}
    if context:  # what else the run depends on (task, condition, genome shape, ...)
        identity["context"] = context
    return json.loads(json.dumps(identity))  # as it reads back (tuples become lists)


def save_checkpoint(
    path: Path,
    run_seed: int,
    settings: GASettings,
    generation: int,
    population,
    history: list[dict],
    cache: dict,
    context: dict | None = None,
) -> None:
    """The evaluated generation (each individual with its own result), the history and
    the fitness cache, as one atomic JSON file."""
    data = {
        "format": CHECKPOINT_FORMAT,
        "identity": _identity(run_seed, settings, context),
        "generation": generation,
        "population": [ind.to_dict() | {"result": ind.result} for ind in population],
        "history": history,
        "cache": cache,
    }
    save_json_checkpoint(path, data)


def load_checkpoint(
    path: Path, run_seed: int, settings: GASettings, context: dict | None = None
) -> dict | None:
    """The checkpoint at ``path``, or None; refuses one written by a different run."""
    return load_json_checkpoint(path, CHECKPOINT_FORMAT, _identity(run_seed, settings, context))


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
    context: dict | None = None,
) -> RunResult:
    """Evolve, checkpointing every generation; resumes from ``checkpoint`` if it exists.
    ``context`` (JSON data: task, condition, ...) joins the checkpoint's identity, so a
    checkpoint of another configuration is refused, not resumed."""
    state = load_checkpoint(checkpoint, run_seed, settings, context)
    if state is None:
        history: list[dict] = []
        cache: dict = {}
        population = toolbox.population(initial_rng(run_seed), settings.population)
        start = 0
    else:  # the evaluated generation of the checkpoint, each with its own result
        history, cache = state["history"], state["cache"]
        population = [_restored(d) for d in state["population"]]
        start = state["generation"] + 1
    for generation in range(start, settings.generations + 1):
        if generation > 0:
            previous = generation - 1
            order = rank(fitnesses(population), settings.ties, tie_rng(run_seed, previous))
            rng = breeding_rng(run_seed, previous)
            population = breed(population, order, toolbox, rng, settings)
        t0 = time.perf_counter()
        n_evaluated = evaluate_population(population, evaluate_many, cache)
        stats = generation_stats(generation, population, n_evaluated, time.perf_counter() - t0)
        history.append(stats)
        save_checkpoint(
            checkpoint, run_seed, settings, generation, population, history, cache, context
        )
        if on_generation is not None:
            on_generation(stats, population)
    best = population[int(np.argmax(fitnesses(population)))]  # the record's best
    return RunResult(population, history, best)


def _restored(data: dict):
    ind = individual_from_dict(data)
    ind.result = data["result"]
    ind.fitness.values = (data["result"]["fitness"],)
    return ind
