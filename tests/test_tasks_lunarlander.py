"""LunarLander-v3: a registered task without a twin, evaluated on the gymnasium path
(needs the optional extra ``morphoplast[box2d]``, which CI installs)."""

from functools import partial

import numpy as np
import pytest
from morphoplast.development import grow_network
from morphoplast.development.genome import random_genome
from morphoplast.envs import TASKS, make_env
from morphoplast.evaluation.evaluator import Episodes, Points, evaluate
from morphoplast.evaluation.oracle import evaluate_on_env
from morphoplast.evaluation.rollout import LENGTH, TOTAL
from morphoplast.evo.executors import make_executor
from morphoplast.evo.fitness import FitnessTask, fitness_batch, individual_fitness

pytest.importorskip("Box2D", reason="LunarLander needs morphoplast[box2d]")

SPEC = TASKS["lunarlander"]


def _genomes(count, first=300):
    out = []
    for seed in range(first, first + 200):
        genome = random_genome(seed, 10, 10)
        net = grow_network(genome, SPEC.obs_dim, SPEC.n_actions)
        if net.n_neurons >= SPEC.min_neurons and net.n_edges >= 5:
            out.append((genome, net))
            if len(out) == count:
                break
    return out


def test_lunarlander_runs_on_the_gymnasium_path():
    assert not SPEC.has_twin and SPEC.max_steps == 1000 and SPEC.extra == "box2d"
    (_, net), *_ = _genomes(1)
    episodes = Episodes("lunarlander", seeds=(42, 43))
    points = Points([0.0, -0.05], [0.0, 0.01], [0, 0])
    ev = evaluate(net, episodes, points)  # "compiled" falls back to the gymnasium path
    stats = evaluate_on_env(net, make_env("lunarlander"), points, seeds=(42, 43))
    assert np.array_equal(ev.rewards, stats[..., TOTAL])
    assert np.array_equal(ev.lengths, stats[..., LENGTH])
    assert ((ev.lengths >= 1) & (ev.lengths <= 1000)).all()
    fitness = ev.fitness("lunarlander")
    expected = np.clip((ev.rewards.mean(axis=1) + 200.0) / 400.0, 0.0, 1.0)
    assert np.allclose(fitness, expected) and ((fitness >= 0) & (fitness <= 1)).all()


def test_lunarlander_fitness_in_parallel_worker_processes():
    task = FitnessTask("lunarlander", seeds=(42,))
    individuals = [
        {"genome": genome.to_dict(), "eta": eta, "decay": 0.01}
        for (genome, _), eta in zip(_genomes(2), (0.0, -0.02), strict=True)
    ]
    serial = fitness_batch(task, individuals)
    executor = make_executor("processes", workers=2)
    try:
        parallel = executor.map(partial(individual_fitness, task), individuals)
    finally:
        executor.close()
    assert parallel == serial
    assert all(r["evaluated"] for r in serial)
