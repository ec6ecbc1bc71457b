"""Conditions A / B / C of the co-evolution study (spec section 7).

A: no plasticity (eta = lambda = 0). B: plasticity fixed at the characterisation defaults.
C: eta and lambda are two extra genes, initialised uniformly in their ranges, inherited
from a random parent at crossover and mutated with Gaussian steps (clipped).
D (EXTENSIONS.md E2): as C, plus the chosen rule's named parameters as further genes after
eta and lambda (``rule_genes``: name, low, high, sigma each), drawn, inherited and mutated
the same way and in that order.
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
    rule_genes: tuple[tuple[str, float, float, float], ...] = ()  # D: (name, low, high, sigma)

    def __post_init__(self) -> None:
        lo, hi = self.eta_range
        dlo, dhi = self.decay_range
        if self.evolved and not (lo < hi and dlo < dhi):
            raise ValueError(f"condition {self.name}: empty eta or lambda range")
        if self.evolved and (self.eta_sigma < 0 or self.decay_sigma < 0):
            raise ValueError(f"condition {self.name}: mutation sigmas must be >= 0")
        genes = tuple(_rule_gene(self.name, g) for g in self.rule_genes)
        if len({g[0] for g in genes}) != len(genes):
            raise ValueError(f"condition {self.name}: a rule gene is listed twice")
        if genes and not self.evolved:
            raise ValueError(f"condition {self.name}: rule genes need an evolved condition")
        object.__setattr__(self, "rule_genes", genes)

    @property
    def rule_gene_names(self) -> tuple[str, ...]:
        return tuple(g[0] for g in self.rule_genes)

    def initial_rule_params(self, rng: np.random.Generator) -> dict[str, float]:
        """A new individual's rule genes, each uniform in its range, in order."""
        return {name: float(rng.uniform(lo, hi)) for name, lo, hi, _ in self.rule_genes}

    def inherit_rule_params(self, a: dict, b: dict, rng: np.random.Generator) -> dict:
        """A child's rule genes, each from a random parent (one coin per gene, in order)."""
        return {name: (a if rng.random() < 0.5 else b)[name] for name in self.rule_gene_names}

    def mutate_rule_params(self, params: dict, rng: np.random.Generator) -> dict:
        """Each rule gene moves with probability ``gene_mutation_rate`` by a clipped
        Gaussian step (drawn after eta's and lambda's, in order)."""
        params = dict(params)
        for name, lo, hi, sigma in self.rule_genes:
            if rng.random() < self.gene_mutation_rate:
                params[name] = float(np.clip(params[name] + rng.normal(0.0, sigma), lo, hi))
        return params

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


def _rule_gene(condition: str, gene) -> tuple[str, float, float, float]:
    """(name, low, high, sigma), checked."""
    try:
        name, lo, hi, sigma = gene
        lo, hi, sigma = float(lo), float(hi), float(sigma)
    except (TypeError, ValueError):
        raise ValueError(
            f"condition {condition}: a rule gene is name: {{range: [low, high], sigma: s}}, "
            f"got {gene!r}"
        ) from None
    if not (np.isfinite([lo, hi, sigma]).all() and lo < hi and sigma >= 0):
        raise ValueError(
            f"condition {condition}: rule gene {name!r} needs finite low < high and sigma >= 0, "
            f"got range [{lo}, {hi}], sigma {sigma}"
        )
    return str(name), lo, hi, sigma


def rule_genes_from_config(genes: dict | None) -> tuple:
    """``plasticity.D.genes`` (name -> {range: [low, high], sigma: s}) as rule genes."""
    genes_out = []
    for name, spec in (genes or {}).items():
        if not isinstance(spec, dict):
            raise ValueError(
                f"plasticity.D.genes.{name}: expected {{range: [low, high], sigma: s}}"
            )
        genes_out.append((name, *(spec.get("range") or (None, None)), spec.get("sigma")))
    return tuple(genes_out)


def make_condition(name: str, task: str, **overrides) -> Condition:
    """Condition A, B, C or D for ``task`` with the paper's values, any field overridable
    (D also needs ``rule_genes``)."""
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
    base["D"] = base["C"] | {"name": "D"}
    if name not in base:
        raise ValueError(f"unknown condition {name!r}; conditions are A, B, C, D")
    if "genes" in overrides:  # the config's spelling of rule_genes
        overrides = dict(overrides)
        genes = overrides.pop("genes")
        if genes is not None:
            if name != "D":
                raise ValueError(f"plasticity.{name}.genes: only condition D has rule genes")
            overrides["rule_genes"] = rule_genes_from_config(genes)
    if name == "D" and not overrides.get("rule_genes"):
        raise ValueError(
            "condition D co-evolves the rule's parameters: set plasticity.D.genes, e.g. "
            "plasticity.D.genes={A: {range: [-1, 1], sigma: 0.1}}"
        )
    fields = base[name] | {
        k: (tuple(v) if isinstance(v, list) else v) for k, v in overrides.items() if v is not None
    }
    return Condition(**fields)
