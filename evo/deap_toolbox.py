"""A DEAP-conventional toolbox: MorphoNAS genomes for DEAP's own algorithms and operators.

The GA of spec section 7 (:mod:`.algorithm`) keeps its own loop and operators. This
toolbox is for everything else DEAP offers: an individual is the flat gene vector (54
genes for 3 morphogens, 12 + 11n + n^2 for n; condition C appends eta and lambda: 56) as a
``list`` subclass with a ``fitness``, so ``algorithms.eaSimple``, ``eaMuPlusLambda``,
``tools.selNSGA2``, ``cxSimulatedBinaryBounded``, ``mutPolynomialBounded``, ``cxBlend``,
``mutGaussian``... apply directly::

    toolbox = deap_toolbox("C", task="cartpole", seed=1)
    population = toolbox.population(n=20)
    hof, stats = tools.HallOfFame(1), tools.Statistics(lambda ind: ind.fitness.values)
    stats.register("max", np.max)
    population, logbook = algorithms.eaSimple(
        population, toolbox, cxpb=0.5, mutpb=0.3, ngen=10, stats=stats, halloffame=hof
    )

Genome genes live in [0, 1] (``genome.encode``), eta and lambda in the condition's ranges;
``toolbox.low`` / ``toolbox.up`` are the per-gene bounds the bounded operators take.
``evaluate(ind)`` decodes, grows and runs the one evaluator (the campaign's fitness:
spec section 5); ``map`` sends a generation's evaluations to the executor as one batch.
DEAP's operators and algorithms draw from Python's ``random``, which the toolbox seeds
(with numpy's generator for sampling genomes), so a run is a function of its seed,
whatever the executor.
"""

from __future__ import annotations

import random
from collections.abc import Sequence
from dataclasses import dataclass
from functools import partial
from typing import Any

import numpy as np
from deap import base, creator, tools

from ..development import GenomeError, decode, encode, random_genome
from ..development.genome import vector_length
from ..development.variation import crossover, mutate
from ..envs.tasks import task_spec
from .conditions import Condition, make_condition
from .executors import make_executor
from .fitness import FitnessTask, individual_fitness

OBJECTIVES = {"fitness": 1.0, "edges": -1.0, "neurons": -1.0}
"""What ``evaluate`` can return, with DEAP's weight (maximise fitness, minimise size)."""
OPERATORS = ("sbx", "morphonas")
TASK_GRIDS = {"cartpole": 10, "acrobot": 20}  # the paper's initial grids


def _vector_class(objectives: tuple[str, ...]) -> type:
    """``creator.MorphoVector_<objectives>``: a list with a fitness of those weights."""
    suffix = "_".join(objectives)
    fitness, vector = f"MorphoFitness_{suffix}", f"MorphoVector_{suffix}"
    if not hasattr(creator, fitness):
        creator.create(fitness, base.Fitness, weights=tuple(OBJECTIVES[o] for o in objectives))
    if not hasattr(creator, vector):
        creator.create(vector, list, fitness=getattr(creator, fitness))
    return getattr(creator, vector)


@dataclass(frozen=True)
class GeneLayout:
    """Where a flat individual's genes are: genome genes, then eta and lambda in C."""

    condition: Condition

    def split(self, vector: Sequence[float]) -> tuple[list[float], float, float]:
        values = list(vector)
        c = self.condition
        if not c.evolved:
            return values, c.eta, c.decay
        eta = float(np.clip(values[-2], *c.eta_range))
        decay = float(np.clip(values[-1], *c.decay_range))
        return values[:-2], eta, decay

    def join(self, genome_genes: Sequence[float], eta: float, decay: float) -> list[float]:
        extra = [eta, decay] if self.condition.evolved else []
        return [float(v) for v in genome_genes] + extra

    def bounds(self, num_morphogens: int) -> tuple[list[float], list[float]]:
        n = vector_length(num_morphogens)
        low, up = [0.0] * n, [1.0] * n
        if self.condition.evolved:
            low += [self.condition.eta_range[0], self.condition.decay_range[0]]
            up += [self.condition.eta_range[1], self.condition.decay_range[1]]
        return low, up


def evaluate_vector(
    task: FitnessTask, layout: GeneLayout, objectives: tuple[str, ...], vector: Sequence[float]
) -> tuple[float, ...]:
    """DEAP's ``evaluate``: the fitness tuple of one flat individual. A vector that does not
    decode into a genome gets fitness 0 (and no edges), like any failed individual."""
    genes, eta, decay = layout.split(vector)
    try:
        genome = decode(genes)
    except GenomeError:
        result = {"fitness": 0.0, "n_edges": 0, "n_neurons": 0}
    else:
        result = individual_fitness(task, {"genome": genome.to_dict(), "eta": eta, "decay": decay})
    values = {"fitness": result["fitness"], "edges": result["n_edges"]}
    values["neurons"] = result["n_neurons"]
    return tuple(float(values[o]) for o in objectives)


class _BatchMap:
    """``toolbox.map``: the toolbox's own evaluations go to the executor as one batch (as
    plain lists: DEAP's creator classes need not exist in a worker); anything else runs
    here, like the builtin ``map``."""

    def __init__(self, executor, toolbox):
        self.executor, self.toolbox = executor, toolbox

    def __call__(self, fn, items):
        items = list(items)
        if fn is self.toolbox.evaluate:
            return self.executor.map(fn, [list(item) for item in items])
        return [fn(item) for item in items]


def deap_toolbox(
    condition: str | Condition = "C",
    task: str | FitnessTask = "cartpole",
    seed: int = 0,
    executor: Any = None,
    objectives: Sequence[str] = ("fitness",),
    operators: str = "sbx",
    grid: int | None = None,
    num_morphogens: int = 3,
    growth_steps: int = 200,
) -> base.Toolbox:
    """A seeded DEAP toolbox for ``condition`` (A, B, C or a :class:`Condition`) on ``task``.

    ``operators``: ``sbx`` registers DEAP's ``cxSimulatedBinaryBounded`` and
    ``mutPolynomialBounded`` (crowding 20, one gene in ``len`` mutated on average) within
    the gene bounds; ``morphonas`` the published crossover and mutation (spec section 7),
    in DEAP's convention (in place, returning tuples). ``executor``: ``serial``,
    ``processes``, ``dask`` or an executor object; default serial. ``select`` is a
    3-tournament for one objective and ``selNSGA2`` for several.
    """
    fitness_task = task if isinstance(task, FitnessTask) else FitnessTask(task_spec(task).name)
    if isinstance(condition, str):
        condition = make_condition(condition, fitness_task.task)
    objectives = tuple(objectives)
    unknown = [o for o in objectives if o not in OBJECTIVES]
    if not objectives or unknown:
        raise ValueError(f"unknown objective(s) {unknown}; choose from {', '.join(OBJECTIVES)}")
    if operators not in OPERATORS:
        raise ValueError(f"unknown operators {operators!r}; use one of {', '.join(OPERATORS)}")
    if executor is None or isinstance(executor, str):
        executor = make_executor(executor or "serial")
    fitness_task.episodes()  # an unknown variant or rule fails here, before any work
    size = grid or TASK_GRIDS.get(fitness_task.task, 10)
    layout = GeneLayout(condition)
    vector_class = _vector_class(objectives)
    rng = np.random.default_rng(seed)
    random.seed(seed)

    toolbox = base.Toolbox()
    toolbox.low, toolbox.up = layout.bounds(num_morphogens)
    toolbox.layout, toolbox.rng = layout, rng

    def individual():
        genome = random_genome(rng, size, size, growth_steps, num_morphogens)
        eta, decay = condition.eta, condition.decay
        if condition.evolved:
            eta, decay = rng.uniform(*condition.eta_range), rng.uniform(*condition.decay_range)
        return vector_class(layout.join(encode(genome), eta, decay))

    def mate_morphonas(a, b):
        """Two children of the published crossover, each plasticity gene from a random
        parent (spec section 7), written over the parents."""
        pa, pb = layout.split(a), layout.split(b)
        ga, gb = decode(pa[0]), decode(pb[0])
        children = []
        for first, second in ((ga, gb), (gb, ga)):
            genome = crossover(first, second, rng)
            eta = (pa if rng.random() < 0.5 else pb)[1]
            decay = (pa if rng.random() < 0.5 else pb)[2]
            children.append(layout.join(encode(genome), eta, decay))
        a[:], b[:] = children
        return a, b

    def mutate_morphonas(ind):
        """The published mutation; in C each plasticity gene moves with its own chance."""
        genes, eta, decay = layout.split(ind)
        eta, decay = condition.mutate_plasticity(eta, decay, rng)
        ind[:] = layout.join(encode(mutate(decode(genes), rng)), eta, decay)
        return (ind,)

    toolbox.register("individual", individual)
    toolbox.register("population", tools.initRepeat, list, toolbox.individual)
    toolbox.register("evaluate", partial(evaluate_vector, fitness_task, layout, objectives))
    toolbox.register("map", _BatchMap(executor, toolbox))
    if operators == "sbx":
        bounds = {"low": toolbox.low, "up": toolbox.up}
        toolbox.register("mate", tools.cxSimulatedBinaryBounded, eta=20.0, **bounds)
        indpb = 1.0 / len(toolbox.low)
        toolbox.register("mutate", tools.mutPolynomialBounded, eta=20.0, indpb=indpb, **bounds)
    else:
        toolbox.register("mate", mate_morphonas)
        toolbox.register("mutate", mutate_morphonas)
    if len(objectives) == 1:
        toolbox.register("select", tools.selTournament, tournsize=3)
    else:
        toolbox.register("select", tools.selNSGA2)
    toolbox.executor = executor
    return toolbox


def genome_of(toolbox: base.Toolbox, individual: Sequence[float]) -> dict[str, Any]:
    """The genome (JSON dict) and plasticity of a flat individual, e.g. a hall-of-famer."""
    genes, eta, decay = toolbox.layout.split(individual)
    return {"genome": decode(genes).to_dict(), "eta": eta, "decay": decay}
