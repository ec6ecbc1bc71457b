"""Conditions A / B / C of the co-evolution study (spec section 7).

A: no plasticity (eta = lambda = 0). B: plasticity fixed at the characterisation defaults.
C: eta and lambda are two extra genes, initialised uniformly in their ranges, inherited
from a random parent at crossover and mutated with Gaussian steps (clipped).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

# Per task: condition B's fixed point and condition C's ranges and mutation sigmas.
TASK_PLASTICITY = {
    "cartpole": {"fixed": (-0.01, 0.01), "eta_range": (-0.5, 0.5), "eta_sigma": 0.05},
    "acrobot": {"fixed": (-0.001, 0.05), "eta_range": (-0.1, 0.1), "eta_sigma": 0.005},
    # EXTENSIONS.md E1 tasks (no published values): CartPole's B point and C ranges
    "mountaincar": {"fixed": (-0.01, 0.01), "eta_range": (-0.5, 0.5), "eta_sigma": 0.05},
    "mountaincar_continuous": {"fixed": (-0.01, 0.01), "eta_range": (-0.5, 0.5), "eta_sigma": 0.05},
    "pendulum": {"fixed": (-0.01, 0.01), "eta_range": (-0.5, 0.5), "eta_sigma": 0.05},
    "lunarlander": {"fixed": (-0.01, 0.01), "eta_range": (-0.5, 0.5), "eta_sigma": 0.05},
}
DECAY_RANGE = (0.0, 0.1)
DECAY_SIGMA = 0.005
GENE_MUTATION_RATE = 0.3  # chance that each of eta, lambda moves when a child is mutated


@dataclass(frozen=True)
class Condition:
    """How a run treats plasticity."""

    name: str
    evolved: bool  # C: eta and lambda are genes
    eta: float = 0.0  # A and B: the fixed values
    decay: float = 0.0
    eta_range: tuple[float, float] = (0.0, 0.0)
    decay_range: tuple[float, float] = DECAY_RANGE
    eta_sigma: float = 0.0
    decay_sigma: float = DECAY_SIGMA
    gene_mutation_rate: float = GENE_MUTATION_RATE

    def __post_init__(self) -> None:
        lo, hi = self.eta_range
        dlo, dhi = self.decay_range
        if self.evolved and not (lo < hi and dlo < dhi):
            raise ValueError(f"condition {self.name}: empty eta or lambda range")
        if self.evolved and (self.eta_sigma < 0 or self.decay_sigma < 0):
            raise ValueError(f"condition {self.name}: mutation sigmas must be >= 0")

    def mutate_plasticity(
        self, eta: float, decay: float, rng: np.random.Generator
    ) -> tuple[float, float]:
        """A mutated child's plasticity genes (C only; A and B keep theirs): each moves with
        probability ``gene_mutation_rate`` by a clipped Gaussian step, eta first (the
        published draws: ``u() < rate``, then ``normal(0, sigma)`` only if it moves)."""
        if not self.evolved:
            return eta, decay
        if rng.random() < self.gene_mutation_rate:
            eta = float(np.clip(eta + rng.normal(0.0, self.eta_sigma), *self.eta_range))
        if rng.random() < self.gene_mutation_rate:
            decay = float(np.clip(decay + rng.normal(0.0, self.decay_sigma), *self.decay_range))
        return eta, decay


def make_condition(name: str, task: str, **overrides) -> Condition:
    """Condition A, B or C for ``task`` with the paper's values, any field overridable."""
    if task not in TASK_PLASTICITY:
        raise ValueError(
            f"no plasticity defaults for task {task!r}; known: {sorted(TASK_PLASTICITY)}"
        )
    defaults = TASK_PLASTICITY[task]
    base = {
        "A": dict(name="A", evolved=False),
        "B": dict(name="B", evolved=False, eta=defaults["fixed"][0], decay=defaults["fixed"][1]),
        "C": dict(
            name="C", evolved=True, eta_range=defaults["eta_range"], eta_sigma=defaults["eta_sigma"]
        ),
    }
    if name not in base:
        raise ValueError(f"unknown condition {name!r}; conditions are A, B, C")
    fields = base[name] | {
        k: (tuple(v) if isinstance(v, list) else v) for k, v in overrides.items() if v is not None
    }
    return Condition(**fields)
