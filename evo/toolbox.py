"""DEAP types and a toolbox per condition.

An individual is a MorphoNAS genome (its 54 genes for 3 morphogens, more for more) plus,
in condition C, the two co-evolved genes eta and lambda: 56 genes; in condition D also the
rule's co-evolved named parameters (``params``), after eta and lambda. The registered
operators take an explicit ``numpy.random.Generator`` (the generation's), so a run is a
pure function of its seed:

* ``toolbox.individual(rng)``, ``toolbox.population(rng, n)``
* ``toolbox.mate(a, b, rng) -> child`` and ``toolbox.mutate(ind, rng) -> child``

``operators.crossover`` / ``operators.mutation`` choose MorphoNAS's own operators (the
published ones, spec section 7) or DEAP's on the flat [0, 1] vector: ``uniform``
(``tools.cxUniform``), ``gaussian`` (``tools.mutGaussian``, clipped) or ``polynomial``
(``tools.mutPolynomialBounded``). DEAP's operators draw from Python's ``random``; it is
seeded from the generation's generator right before each call. The flat vector clamps
integer genes to their encodable ranges (e.g. grids of 10..200), see ``genome.encode``.
Ranking (elites, parents) is the GA's own, :func:`.ranking.rank` with the published tie
order; for DEAP's algorithms and selections use :mod:`.deap_toolbox`.
"""

from __future__ import annotations

import hashlib
import json
import random
from dataclasses import dataclass
from typing import Any

import numpy as np
from deap import base, creator, tools

from ..development.genome import Genome, decode, encode, random_genome
from ..development.variation import crossover, mutate
from .conditions import Condition


class MorphoIndividual:
    """Genome + plasticity genes (eta, lambda and, in condition D, the rule's named
    parameters ``params``); ``fitness`` is added by DEAP's creator."""

    def __init__(
        self, genome: Genome, eta: float = 0.0, decay: float = 0.0, params: dict | None = None
    ):
        self.genome = genome
        self.eta = float(eta)
        self.decay = float(decay)
        self.params = {str(k): float(v) for k, v in (params or {}).items()}

    def key(self) -> str:
        """The individual's identity: the genome and its plasticity, exactly."""
        plasticity = [self.eta, self.decay] + ([self.params] if self.params else [])
        text = json.dumps([self.genome.to_dict(), *plasticity])
        return hashlib.sha1(text.encode()).hexdigest()

    def cache_key(self) -> str:
        """The published GA's fitness-cache key (GA_EXACT.md section 5): the genome's
        reference bytes (float genes as float32) and eta, lambda rounded to 8 decimals.
        Coarser than :meth:`key`; the GA keeps its collisions, as the published runs did.
        (+ 0.0 makes -0.0 and 0.0 one key, as they are one dict key in the reference.)"""
        digest = hashlib.sha256(self.genome.reference_bytes()).hexdigest()
        key = f"{digest}:{round(self.eta, 8) + 0.0!r}:{round(self.decay, 8) + 0.0!r}"
        for name, value in self.params.items():  # condition D's genes, the same way
            key += f":{name}={round(value, 8) + 0.0!r}"
        return key

    def to_dict(self) -> dict[str, Any]:
        data = {"genome": self.genome.to_dict(), "eta": self.eta, "decay": self.decay}
        if self.params:
            data["params"] = dict(self.params)
        return data

    def __repr__(self) -> str:
        return (
            f"MorphoIndividual(eta={self.eta:+.4g}, decay={self.decay:.4g}, key={self.key()[:8]})"
        )


if not hasattr(creator, "FitnessMax"):
    creator.create("FitnessMax", base.Fitness, weights=(1.0,))
if not hasattr(creator, "MorphoIndividual"):
    creator.create("MorphoIndividual", MorphoIndividual, fitness=creator.FitnessMax)


def make_individual(genome: Genome, eta: float = 0.0, decay: float = 0.0, params=None):
    return creator.MorphoIndividual(genome, eta, decay, params)


def individual_from_dict(data: dict[str, Any]):
    ind = make_individual(
        Genome.from_dict(data["genome"]),
        data.get("eta", 0.0),
        data.get("decay", 0.0),
        data.get("params"),
    )
    if data.get("fitness") is not None:
        ind.fitness.values = (float(data["fitness"]),)
    return ind


@dataclass(frozen=True)
class GenomeShape:
    """The initial genomes of a campaign (spec section 7: the task's grid, 200 steps)."""

    size_x: int
    size_y: int
    max_growth_steps: int = 200
    num_morphogens: int = 3


@dataclass(frozen=True)
class Operators:
    crossover: str = "morphonas"  # morphonas | uniform
    mutation: str = "morphonas"  # morphonas | gaussian | polynomial
    indpb: float = 0.1  # per-gene probability for DEAP's operators
    sigma: float = 0.05  # gaussian step on the [0, 1] vector
    eta_poly: float = 20.0  # polynomial mutation crowding degree

    def __post_init__(self) -> None:
        if self.crossover not in ("morphonas", "uniform"):
            raise ValueError(f"unknown crossover {self.crossover!r}; use morphonas or uniform")
        if self.mutation not in ("morphonas", "gaussian", "polynomial"):
            raise ValueError(
                f"unknown mutation {self.mutation!r}; use morphonas, gaussian or polynomial"
            )
        if not 0.0 <= self.indpb <= 1.0:
            raise ValueError(f"operators.indpb must be in [0, 1], got {self.indpb}")


def _seed_python_random(rng: np.random.Generator) -> None:
    random.seed(int(rng.integers(0, 2**63 - 1)))


def _vector_crossover(a: Genome, b: Genome, rng: np.random.Generator, indpb: float) -> Genome:
    va, vb = list(encode(a)), list(encode(b))
    if len(va) != len(vb):  # different morphogen counts: take one parent's layout
        return a if rng.random() < 0.5 else b
    _seed_python_random(rng)
    child, _ = tools.cxUniform(va, vb, indpb)
    return decode(child)


def _vector_mutation(g: Genome, rng: np.random.Generator, ops: Operators) -> Genome:
    v = list(encode(g))
    _seed_python_random(rng)
    if ops.mutation == "gaussian":
        (v,) = tools.mutGaussian(v, mu=0.0, sigma=ops.sigma, indpb=ops.indpb)
    else:
        (v,) = tools.mutPolynomialBounded(v, eta=ops.eta_poly, low=0.0, up=1.0, indpb=ops.indpb)
    return decode(np.clip(v, 0.0, 1.0))


def make_toolbox(
    condition: Condition, shape: GenomeShape, operators: Operators | None = None
) -> base.Toolbox:
    ops = operators or Operators()
    toolbox = base.Toolbox()

    def individual(rng: np.random.Generator):
        genome = random_genome(
            rng, shape.size_x, shape.size_y, shape.max_growth_steps, shape.num_morphogens
        )
        if condition.evolved:
            eta = rng.uniform(*condition.eta_range)
            decay = rng.uniform(*condition.decay_range)
            return make_individual(genome, eta, decay, condition.initial_rule_params(rng))
        return make_individual(genome, condition.eta, condition.decay)

    def population(rng: np.random.Generator, n: int):
        return [individual(rng) for _ in range(n)]

    def mate(a, b, rng: np.random.Generator):
        if ops.crossover == "morphonas":
            genome = crossover(a.genome, b.genome, rng)
        else:
            genome = _vector_crossover(a.genome, b.genome, rng, ops.indpb)
        if condition.evolved:  # each plasticity gene from a random parent
            eta = (a if rng.random() < 0.5 else b).eta
            decay = (a if rng.random() < 0.5 else b).decay
            params = condition.inherit_rule_params(a.params, b.params, rng)
            return make_individual(genome, eta, decay, params)
        return make_individual(genome, condition.eta, condition.decay)

    def mutate_individual(ind, rng: np.random.Generator):
        if ops.mutation == "morphonas":
            genome = mutate(ind.genome, rng)
        else:
            genome = _vector_mutation(ind.genome, rng, ops)
        eta, decay = condition.mutate_plasticity(ind.eta, ind.decay, rng)
        return make_individual(genome, eta, decay, condition.mutate_rule_params(ind.params, rng))

    toolbox.register("individual", individual)
    toolbox.register("population", population)
    toolbox.register("mate", mate)
    toolbox.register("mutate", mutate_individual)
    toolbox.register(
        "clone",
        lambda ind: individual_from_dict(
            ind.to_dict() | {"fitness": ind.fitness.values[0] if ind.fitness.valid else None}
        ),
    )
    return toolbox
