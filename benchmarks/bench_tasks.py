"""Evaluations per second per core on the EXTENSIONS.md E1 tasks: numba twin vs the
gymnasium path.

    python benchmarks/bench_tasks.py [--networks 3] [--seeds 20]

One *evaluation* = one network x one grid point x 20 episodes (seeds 42..61). Networks:
random 10x10 genomes developed for the task whose outputs are reachable from the inputs
(so the action changes with the observation), weights scaled by 0.3 (unscaled random
networks saturate and play one action). Points: the frozen baseline plus 4 plastic
points, evaluated in one call, as sweeps do; the same call on the same networks with
``backend="gym"`` (the NumPy controller on real gymnasium) is the gymnasium path. One
core; times are the process's CPU time (``time.process_time``), so other load on the
machine inflates them little; the two paths are timed alternately, best of ``--rounds``,
so a slow spell of the machine falls on both. Both paths spend most of their time in the
controller (T = D + 2 thinking iterations per environment step), not in the environment.
LunarLander has no twin: its row is the gymnasium path only.
"""

from __future__ import annotations

import argparse
import time
from dataclasses import replace

import numpy as np
from morphoplast.development import grow_network
from morphoplast.development.genome import random_genome
from morphoplast.envs import TASKS
from morphoplast.evaluation.evaluator import Episodes, Points, evaluate

POINTS = Points([0.0, -0.03, 0.03, -0.01, 0.01], [0.0, 0.01, 0.01, 0.0, 0.0], 0)


def _reaches(net) -> bool:
    seen, frontier = set(net.inputs.tolist()), list(net.inputs.tolist())
    while frontier:
        node = frontier.pop()
        for nxt in net.post[net.pre == node].tolist():
            if nxt not in seen:
                seen.add(nxt)
                frontier.append(nxt)
    return set(net.outputs.tolist()) <= seen


def networks(task: str, count: int):
    spec = TASKS[task]
    out = []
    for seed in range(1000, 3000):
        net = grow_network(random_genome(seed, 10, 10), spec.obs_dim, spec.n_actions)
        if net.n_neurons >= spec.min_neurons and net.n_edges >= 5 and _reaches(net):
            out.append(replace(net, weight=net.weight * 0.3))
            if len(out) == count:
                break
    return out


def rate(nets, episodes, backend) -> tuple[float, float]:
    """(evaluations / s, environment steps / s) of ``evaluate`` on ``backend``."""
    evaluate(nets[0], Episodes(episodes.task, seeds=episodes.seeds[:1]), POINTS, backend)
    start = time.process_time()  # CPU time: other load on the machine does not count
    steps = 0.0
    for net in nets:
        steps += float(np.nansum(evaluate(net, episodes, POINTS, backend).lengths))
    seconds = time.process_time() - start
    return len(nets) * len(POINTS) / seconds, steps / seconds


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--networks", type=int, default=2)
    parser.add_argument("--seeds", type=int, default=20)
    parser.add_argument("--rounds", type=int, default=3)
    args = parser.parse_args()
    seeds = tuple(range(42, 42 + args.seeds))
    print(f"{'task':<24} {'twin eval/s':>12} {'gym eval/s':>11} {'ratio':>8}  (steps/s twin, gym)")
    for task in ("mountaincar", "mountaincar_continuous", "pendulum", "lunarlander"):
        spec = TASKS[task]
        if spec.extra:
            try:
                __import__("Box2D")
            except ImportError:
                print(f"{task:<24} skipped: needs morphoplast[{spec.extra}]")
                continue
        nets = networks(task, args.networks)
        episodes = Episodes(task, seeds=seeds)
        backends = ("gym", "compiled") if spec.has_twin else ("gym",)
        best = dict.fromkeys(backends, (0.0, 0.0))
        for _ in range(args.rounds):  # alternating: a slow spell of the machine hits both
            for backend in backends:
                best[backend] = max(best[backend], rate(nets, episodes, backend))
        gym_rate, gym_steps = best["gym"]
        if not spec.has_twin:
            print(f"{task:<24} {'-':>12} {gym_rate:>11.3f} {'-':>8}  (-, {gym_steps:,.0f})")
            continue
        twin_rate, twin_steps = best["compiled"]
        print(
            f"{task:<24} {twin_rate:>12.1f} {gym_rate:>11.3f} {twin_rate / gym_rate:>7.0f}x"
            f"  ({twin_steps:,.0f}, {gym_steps:,.0f})"
        )


if __name__ == "__main__":
    main()
