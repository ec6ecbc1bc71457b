"""MorphoNAS variation operators (spec section 7): crossover and one-kind mutation.

Both are pure functions of their inputs and a ``numpy.random.Generator``; the GA hands them
the generation's generator, which is what makes a resumed run repeat its draws exactly.
Every draw is the reference's, in its order (GA_EXACT.md section 7): a two-way choice
between values is ``rng.integers(0, 2)`` (index 0 the first), a coin between parents is
``rng.random() < 0.5``; the two consume the generator differently and are not
interchangeable.
"""

from __future__ import annotations

import numpy as np

from .genome import (
    FLAT_SCALARS,
    INHIBITION_RANGE,
    KERNEL_RANGE,
    SCALAR_FLOATS,
    Genome,
    random_morphogen_arrays,
)

CROSSOVER_SCALARS = FLAT_SCALARS
"""The reference's scalar order: max_axon_length is 8th, between the two axon thresholds."""

MUTATION_KINDS = ("size", "steps", "parameter", "morphogens", "matrices")
MUTATION_WEIGHTS = (0.15, 0.15, 0.45, 0.10, 0.15)
MIN_GROWTH_STEPS = 10
MIN_MORPHOGENS = 3


def crossover(a: Genome, b: Genome, rng: np.random.Generator) -> Genome:
    """One child: scalars gene by gene from a random parent; morphogen arrays by the rules of
    spec section 7 (element-wise secretion, row-wise inhibition, whole kernels), or all from
    one parent when the morphogen counts differ."""
    if a.num_morphogens != b.num_morphogens:
        donor = a if rng.random() < 0.5 else b  # drawn before the scalars
        scalars = _scalars_from(a, b, rng)
        arrays = {
            "num_morphogens": donor.num_morphogens,
            "progenitor_secretion_rates": donor.progenitor_secretion_rates,
            "neuron_secretion_rates": donor.neuron_secretion_rates,
            "inhibition_matrix": donor.inhibition_matrix,
            "diffusion_patterns": donor.diffusion_patterns,
        }
        return a.replace(**scalars, **arrays)
    scalars = _scalars_from(a, b, rng)
    n = a.num_morphogens
    pick = rng.random(n) < 0.5
    progenitor = np.where(pick, a.progenitor_secretion_rates, b.progenitor_secretion_rates)
    pick = rng.random(n) < 0.5
    neuron = np.where(pick, a.neuron_secretion_rates, b.neuron_secretion_rates)
    rows = rng.random(n) < 0.5
    inhibition = np.where(rows[:, None], a.inhibition_matrix, b.inhibition_matrix)
    whole = rng.random(n) < 0.5
    kernels = np.where(whole[:, None, None], a.diffusion_patterns, b.diffusion_patterns)
    return a.replace(
        **scalars,
        progenitor_secretion_rates=progenitor,
        neuron_secretion_rates=neuron,
        inhibition_matrix=inhibition,
        diffusion_patterns=kernels,
    )


def _scalars_from(a: Genome, b: Genome, rng: np.random.Generator) -> dict:
    return {name: getattr(a if rng.random() < 0.5 else b, name) for name in CROSSOVER_SCALARS}


def _pick2(rng: np.random.Generator, first, second):
    """The reference's ``rng.choice([first, second])``: one bounded-integer draw."""
    return (first, second)[int(rng.integers(0, 2))]


def mutate(genome: Genome, rng: np.random.Generator) -> Genome:
    """Apply one mutation kind, chosen with the reference's weights."""
    kind = MUTATION_KINDS[rng.choice(len(MUTATION_KINDS), p=MUTATION_WEIGHTS)]
    return _MUTATIONS[kind](genome, rng)


def mutate_size(g: Genome, rng: np.random.Generator) -> Genome:
    axis = _pick2(rng, "size_x", "size_y")
    delta = _pick2(rng, -1, 1)
    return g.replace(**{axis: max(1, getattr(g, axis) + delta)})


def mutate_steps(g: Genome, rng: np.random.Generator) -> Genome:
    delta = int(rng.integers(-20, 21))
    return g.replace(max_growth_steps=max(MIN_GROWTH_STEPS, g.max_growth_steps + delta))


def mutate_parameter(g: Genome, rng: np.random.Generator) -> Genome:
    if rng.random() < 0.9:
        name = SCALAR_FLOATS[rng.integers(len(SCALAR_FLOATS))]
        value = getattr(g, name) * rng.uniform(0.5, 2.0)
        return g.replace(**{name: float(min(max(value, 0.0), 1.0))})
    delta = _pick2(rng, -1, 1)
    return g.replace(max_axon_length=max(1, g.max_axon_length + delta))


def mutate_morphogens(g: Genome, rng: np.random.Generator) -> Genome:
    delta = _pick2(rng, -1, 1)
    n = max(MIN_MORPHOGENS, g.num_morphogens + delta)
    if n == g.num_morphogens:
        return g
    return g.replace(num_morphogens=n, **random_morphogen_arrays(rng, n))


def mutate_matrices(g: Genome, rng: np.random.Generator) -> Genome:
    n = g.num_morphogens
    inhibition = g.inhibition_matrix.copy()
    kernels = g.diffusion_patterns.copy()
    for _ in range(int(rng.integers(1, 4))):
        if rng.integers(0, 2) == 0:
            i, j = rng.integers(n), rng.integers(n)
            inhibition[i, j] = rng.uniform(*INHIBITION_RANGE)
        else:
            k, a, b = rng.integers(n), rng.integers(3), rng.integers(3)
            kernels[k, a, b] = rng.uniform(*KERNEL_RANGE)
            kernels[k] = kernels[k] / kernels[k].sum()
    return g.replace(inhibition_matrix=inhibition, diffusion_patterns=kernels)


_MUTATIONS = {
    "size": mutate_size,
    "steps": mutate_steps,
    "parameter": mutate_parameter,
    "morphogens": mutate_morphogens,
    "matrices": mutate_matrices,
}
