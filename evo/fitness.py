"""Fitness of individuals: genome -> network -> the evaluator on the run's episodes.

The job and result are plain dicts (JSON-able, cheap to send to worker processes or a
Dask cluster); a worker needs nothing but this module.
"""

from __future__ import annotations

import hashlib
from collections import OrderedDict
from dataclasses import asdict, dataclass, fields
from functools import cache
from typing import Any

import numpy as np

from ..development import Genome, grow_network
from ..development.grow import DevelopmentLimitError
from ..evaluation.evaluator import Episodes, Points, check_backend, evaluate
from ..plasticity.rules import get_rule


@dataclass(frozen=True)
class FitnessTask:
    """The run-wide episode settings every individual is evaluated on."""

    task: str
    seeds: tuple[int, ...] = tuple(range(42, 62))
    variant: str | None = None
    switch_step: int | None = None
    rule: str = "hebbian_decay"
    # the evaluator's backend: "compiled" (the reference's bits) or the opt-in "fast"
    backend: str = "compiled"

    def __post_init__(self) -> None:
        check_backend(self.backend)

    def episodes(self) -> Episodes:
        return _episodes(self)

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)


@cache
def _episodes(task: FitnessTask) -> Episodes:
    """One Episodes per process and task: its initial states and physics are built once."""
    return Episodes(task.task, task.seeds, task.variant, task.switch_step, task.rule)


FAILED = {"fitness": 0.0, "mean_reward": None, "n_neurons": 0, "n_edges": 0, "evaluated": False}
"""The result of an individual that cannot be evaluated (e.g. over the development limits)."""


# Fitness is a pure function of (task, network, plasticity point), and a GA meets the same
# network again and again: a mutation often leaves the developed network as it was (in the
# first 40 generations of a run, 62% of condition A's Acrobot evaluations and 56% of
# CartPole's were of a network evaluated before; 16% under condition C, whose eta and
# lambda mutate). So each process remembers its last results by those inputs' bits. The GA
# and its own cache (by genome) see nothing of it: only the evaluator's work is skipped.
MEMO_SIZE = 4096
_memo: OrderedDict[bytes, dict[str, Any]] = OrderedDict()


def _memo_key(task: FitnessTask, net, eta: float, decay: float, params: dict | None) -> bytes:
    """A digest of everything the result depends on: the task, every field of the network
    record (arrays by dtype, shape and bytes) and the point's values as float64 bits."""
    h = hashlib.blake2b(repr(task).encode(), digest_size=20)
    for f in fields(net):
        value = getattr(net, f.name)
        if isinstance(value, np.ndarray):
            value = np.ascontiguousarray(value)
            h.update(f"{f.name} {value.dtype.str} {value.shape}".encode())
            h.update(value.tobytes())
        else:
            h.update(f"{f.name} {value!r}".encode())
    point = [("eta", eta), ("decay", decay), *sorted((params or {}).items())]
    for name, value in point:
        h.update(name.encode())
        h.update(np.asarray(value, dtype=np.float64).tobytes())
    return h.digest()


def network_fitness(
    task: FitnessTask, net, eta: float, decay: float, params: dict | None = None
) -> dict[str, Any]:
    """{"fitness", "mean_reward", "n_neurons", "n_edges", "evaluated"} of a network record
    at one plasticity point (eta, lambda and the rule's named parameters ``params``, the
    rule's defaults for the others), whatever encoding produced it."""
    key = _memo_key(task, net, eta, decay, params)
    if key in _memo:
        _memo.move_to_end(key)
        return dict(_memo[key])
    result = _evaluated_fitness(task, net, eta, decay, params)
    _memo[key] = dict(result)
    if len(_memo) > MEMO_SIZE:
        _memo.popitem(last=False)
    return result


def _evaluated_fitness(task: FitnessTask, net, eta, decay, params) -> dict[str, Any]:
    points = Points.one(eta, decay, params=params)
    ev = evaluate(net, task.episodes(), points, task.backend, weight_changes=False)
    mean = float(ev.rewards[0].mean()) if ev.evaluated else float("nan")
    return {
        "fitness": float(ev.fitness(task.task)[0]),
        "mean_reward": mean if np.isfinite(mean) else None,
        "n_neurons": net.n_neurons,
        "n_edges": net.n_edges,
        "evaluated": bool(ev.evaluated),
    }


def individual_fitness(task: FitnessTask, individual: dict[str, Any]) -> dict[str, Any]:
    """:func:`network_fitness` of a MorphoNAS individual (genome, eta, decay, params)."""
    spec = task.episodes().spec
    try:
        genome = Genome.from_dict(individual["genome"])
        net = grow_network(genome, spec.obs_dim, spec.n_actions, get_rule(task.rule).needs_dominant)
    except DevelopmentLimitError:  # a failed individual scores 0 (spec section 7)
        return dict(FAILED)
    return network_fitness(
        task, net, individual["eta"], individual["decay"], individual.get("params")
    )


def fitness_batch(task: FitnessTask, individuals: list[dict[str, Any]]) -> list[dict[str, Any]]:
    return [individual_fitness(task, ind) for ind in individuals]
