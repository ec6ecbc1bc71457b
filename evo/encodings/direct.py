"""The direct encoding (EXTENSIONS.md E3): a fixed-size recurrent network whose weights
are the genome, evolved by the MorphoNAS GA loop with DEAP's operators.

The run's topology is fixed: ``neurons`` neurons (ids 1..N) and round(density x N (N-1))
distinct ordered pairs without self-loops drawn from ``default_rng(run_seed)``; inputs and
outputs by MORPHONAS.md section 3. The genome is the weight vector, initially
U(-w_max, w_max). Breeding is the published loop (``evo/algorithm.breed``: top 20%
parents, 2 elites, children of two distinct parents mutated with probability 0.3) with
``tools.cxUniform`` and ``tools.mutGaussian`` (clipped to [-w_max, w_max]); Python's
``random`` (DEAP's) is seeded from the generation's generator right before each call, so
a run is a pure function of its seed and a resumed run equals an uninterrupted one.
Conditions A / B / C treat eta and lambda as the MorphoNAS toolbox does.
"""

from __future__ import annotations

import json
import random
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass
from pathlib import Path
from types import SimpleNamespace
from typing import Any

import numpy as np
from deap import tools

from ...fileio import load_json_checkpoint, save_json_checkpoint
from ..algorithm import (
    GASettings,
    RunResult,
    breed,
    breeding_rng,
    generation_record,
    initial_rng,
    tie_rng,
)
from ..conditions import Condition
from ..ranking import rank
from .common import EncodedIndividual
from .jobs import evaluate_jobs
from .phenotype import direct_topology

CHECKPOINT_FORMAT = "morphoplast-direct-checkpoint/1"


@dataclass(frozen=True)
class DirectSettings:
    neurons: int = 20
    density: float = 0.2
    weight_max: float = 1.0
    indpb: float = 0.1  # per-weight probability of cxUniform and mutGaussian
    sigma: float = 0.2  # mutGaussian step

    def __post_init__(self) -> None:
        if self.neurons < 2:
            raise ValueError(f"direct.neurons must be >= 2, got {self.neurons}")
        if not 0.0 < self.density <= 1.0:
            raise ValueError(f"direct.density must be in (0, 1], got {self.density}")
        if not self.weight_max > 0:
            raise ValueError(f"direct.weight_max must be > 0, got {self.weight_max}")
        if not 0.0 <= self.indpb <= 1.0:
            raise ValueError(f"direct.indpb must be in [0, 1], got {self.indpb}")
        if self.sigma < 0:
            raise ValueError(f"direct.sigma must be >= 0, got {self.sigma}")


class DirectIndividual:
    def __init__(self, weights, eta: float, decay: float):
        self.weights = [float(w) for w in weights]
        self.eta = float(eta)
        self.decay = float(decay)
        self.fitness = SimpleNamespace(values=(0.0,))
        self.result: dict | None = None

    def to_dict(self) -> dict[str, Any]:
        return {"weights": self.weights, "eta": self.eta, "decay": self.decay}


def _seed_python_random(rng: np.random.Generator) -> None:
    random.seed(int(rng.integers(0, 2**63 - 1)))


def make_direct_toolbox(condition: Condition, settings: DirectSettings, n_edges: int):
    w = settings.weight_max

    def individual(rng):
        weights = rng.uniform(-w, w, size=n_edges)
        if condition.evolved:
            eta = rng.uniform(*condition.eta_range)
            decay = rng.uniform(*condition.decay_range)
            return DirectIndividual(weights, eta, decay)
        return DirectIndividual(weights, condition.eta, condition.decay)

    def mate(a, b, rng):
        _seed_python_random(rng)
        child, _ = tools.cxUniform(list(a.weights), list(b.weights), settings.indpb)
        if condition.evolved:
            eta = (a if rng.random() < 0.5 else b).eta
            decay = (a if rng.random() < 0.5 else b).decay
            return DirectIndividual(child, eta, decay)
        return DirectIndividual(child, condition.eta, condition.decay)

    def mutate(ind, rng):
        _seed_python_random(rng)
        (v,) = tools.mutGaussian(list(ind.weights), 0.0, settings.sigma, settings.indpb)
        eta, decay = condition.mutate_plasticity(ind.eta, ind.decay, rng)
        return DirectIndividual(np.clip(v, -w, w), eta, decay)

    return SimpleNamespace(
        population=lambda rng, n: [individual(rng) for _ in range(n)],
        mate=mate,
        mutate=mutate,
        clone=lambda ind: DirectIndividual(ind.weights, ind.eta, ind.decay),
    )


def run_direct(
    condition: Condition,
    settings: DirectSettings,
    ga: GASettings,
    run_seed: int,
    evaluate_many,
    checkpoint: Path,
    on_generation: Callable[[dict, list], None] | None = None,
    identity: dict | None = None,
) -> RunResult:
    source, target = direct_topology(settings.neurons, settings.density, run_seed)
    topology = {"neurons": settings.neurons, "source": source.tolist(), "target": target.tolist()}
    toolbox = make_direct_toolbox(condition, settings, len(source))
    identity = json.loads(
        json.dumps(
            {"run_seed": run_seed, "direct": asdict(settings), "ga": asdict(ga)} | (identity or {})
        )
    )
    saved = load_json_checkpoint(checkpoint, CHECKPOINT_FORMAT, identity)
    if saved is None:
        history, cache = [], {}
        population = toolbox.population(initial_rng(run_seed), ga.population)
        start = 0
    else:
        history, cache = saved["history"], saved["cache"]
        population = []
        for d in saved["population"]:
            ind = DirectIndividual(d["weights"], d["eta"], d["decay"])
            ind.result = d["result"]
            ind.fitness.values = (d["result"]["fitness"],)
            population.append(ind)
        start = saved["generation"] + 1
    for generation in range(start, ga.generations + 1):
        if generation > 0:
            previous = generation - 1
            fitness = np.array([ind.fitness.values[0] for ind in population])
            order = rank(fitness, ga.ties, tie_rng(run_seed, previous))
            population = breed(population, order, toolbox, breeding_rng(run_seed, previous), ga)
        t0 = time.perf_counter()
        jobs = [
            {"direct": topology, "weights": ind.weights, "eta": ind.eta, "decay": ind.decay}
            for ind in population
        ]
        results, n_evaluated = evaluate_jobs(jobs, evaluate_many, cache)
        for ind, result in zip(population, results, strict=True):
            ind.result = result
            ind.fitness.values = (result["fitness"],)
        stats = generation_record(
            generation, results, [i.eta for i in population], [i.decay for i in population],
            n_evaluated, time.perf_counter() - t0,
        )  # fmt: skip
        history.append(stats)
        save_json_checkpoint(
            checkpoint,
            {
                "format": CHECKPOINT_FORMAT, "identity": identity, "generation": generation,
                "topology": topology,
                "population": [ind.to_dict() | {"result": ind.result} for ind in population],
                "history": history, "cache": cache,
            },
        )  # fmt: skip
        if on_generation is not None:
            on_generation(stats, population)
    final = [
        EncodedIndividual(
            "direct", {"topology": topology, "weights": i.weights}, i.eta, i.decay, i.result
        )
        for i in population
    ]
    best = max(final, key=lambda ind: ind.fitness.values[0])
    return RunResult(final, history, best)
