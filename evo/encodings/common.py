"""What the non-MorphoNAS GA loops share: statistics, checkpoints, result records."""

from __future__ import annotations

from dataclasses import dataclass, field
from types import SimpleNamespace
from typing import Any

import numpy as np


@dataclass
class EncodedIndividual:
    """A final individual as ``runs/campaign.write_artifacts`` reads it (``to_dict``,
    ``fitness.values``, ``result``)."""

    encoding: str
    genome: Any
    eta: float
    decay: float
    result: dict
    fitness: Any = field(default=None)

    def __post_init__(self) -> None:
        self.fitness = SimpleNamespace(values=(float(self.result["fitness"]),))

    def to_dict(self) -> dict[str, Any]:
        return {
            "encoding": self.encoding,
            "genome": self.genome,
            "eta": self.eta,
            "decay": self.decay,
        }


def generation_stats(
    generation: int,
    results: list[dict],
    etas: list[float],
    decays: list[float],
    n_evaluated: int,
    seconds: float,
    **extra: Any,
) -> dict:
    """The MorphoNAS GA's per-generation record (``evo/algorithm.generation_stats``), so
    ``compare`` reads every encoding's runs alike; the best is the first of the best."""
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
