"""What the non-MorphoNAS GA loops share: statistics, checkpoints, result records."""

from __future__ import annotations

from dataclasses import dataclass, field
from types import SimpleNamespace
from typing import Any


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
