"""The fitness job of every non-MorphoNAS encoding: a plain dict in, a plain dict out.

A job is ``{"eta", "decay"}`` plus what :func:`.phenotype.job_network` reads (a network
record, a CPPN plan with its substrate, or a direct topology with its weights). It is
picklable and JSON-able, so a generation is one batch through any executor
(``evo/executors.py``) and its results do not depend on the executor. The result is the
one MorphoNAS individuals get (``evo/fitness.py``): same evaluator, same fitness.
"""

from __future__ import annotations

import hashlib
import json
from typing import Any

from ..fitness import FitnessTask, network_fitness
from .phenotype import job_network


def job_fitness(task: FitnessTask, job: dict[str, Any]) -> dict[str, Any]:
    """{"fitness", "mean_reward", "n_neurons", "n_edges", "evaluated"} of one job."""
    spec = task.episodes().spec
    net = job_network(job, spec.obs_dim, spec.n_actions)
    return network_fitness(task, net, job["eta"], job["decay"])


def job_key(job: dict[str, Any]) -> str:
    """The job's identity (fitness is a pure function of it): the fitness-cache key."""
    return hashlib.sha1(json.dumps(job, sort_keys=True).encode()).hexdigest()


def evaluate_jobs(jobs: list[dict], evaluate_many, cache: dict) -> tuple[list[dict], int]:
    """Results of ``jobs`` in order; each distinct job not in ``cache`` is evaluated once,
    all of them in one ``evaluate_many`` batch. Returns (results, number evaluated)."""
    keys = [job_key(j) for j in jobs]
    todo: dict[str, dict] = {}
    for key, job in zip(keys, jobs, strict=True):
        if key not in cache:
            todo.setdefault(key, job)
    if todo:
        for key, result in zip(todo, evaluate_many(list(todo.values())), strict=True):
            cache[key] = result
    return [cache[k] for k in keys], len(todo)
