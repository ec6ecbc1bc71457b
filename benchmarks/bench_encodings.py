"""Seconds per generation of each encoding at the paper's population (50), condition C.

    python benchmarks/bench_encodings.py [--task cartpole|acrobot] [--generations 5]
                                         [--encodings morphonas,neat,hyperneat,direct]
                                         [--workers 1] [--seed 1000]

Runs each encoding's real campaign loop (MorphoNAS: ``evo/algorithm.run_ga``; others:
``evo/encodings/runner.run_encoded``; cache, JSON checkpoints, executor; no MLflow) on the
task's 20 episodes (seeds 42..61) and the task's MorphoNAS grid (CartPole 10 x 10,
Acrobot 20 x 20, also HyperNEAT's substrate), and prints the mean seconds per generation
over generations 1.. (generation 0 also pays numba compilation, shown apart) with the
final best fitness and best network size. Costs differ mostly by network size: HyperNEAT
substrates are dense (every cell pair is queried, many pass |w| > 0.2).
"""

from __future__ import annotations

import argparse
import tempfile
import time
from functools import partial
from pathlib import Path

from morphoplast.envs.tasks import task_spec
from morphoplast.evo.algorithm import GASettings, run_ga
from morphoplast.evo.conditions import make_condition
from morphoplast.evo.encodings.runner import encoding_settings, run_encoded
from morphoplast.evo.executors import make_executor
from morphoplast.evo.fitness import FitnessTask, individual_fitness
from morphoplast.evo.toolbox import GenomeShape, make_toolbox

GRID = {"cartpole": 10, "acrobot": 20}


def bench(encoding: str, task: str, generations: int, workers: int, seed: int) -> dict:
    task_spec(task)
    size = GRID.get(task, 10)
    condition = make_condition("C", task)
    fitness = FitnessTask(task)
    ga = GASettings(population=50, generations=generations)
    executor = make_executor("serial" if workers <= 1 else "processes", workers)
    times: list[float] = []
    last = [time.perf_counter()]

    def on_generation(stats, population):
        now = time.perf_counter()
        times.append(now - last[0])
        last[0] = now

    try:
        with tempfile.TemporaryDirectory() as tmp:
            ckpt = Path(tmp) / "checkpoint.json"
            last[0] = time.perf_counter()
            if encoding == "morphonas":
                toolbox = make_toolbox(condition, GenomeShape(size, size))
                evaluate_many = partial(executor.map, partial(individual_fitness, fitness))
                result = run_ga(toolbox, ga, seed, evaluate_many, ckpt, on_generation)
            else:
                settings = encoding_settings(encoding, None, None, (size, size))
                result = run_encoded(
                    encoding, settings, fitness, condition, ga, seed, executor, ckpt,
                    on_generation,
                )  # fmt: skip
    finally:
        executor.close()
    final = result.history[-1]
    rest = times[1:] or times
    return {
        "encoding": encoding,
        "first_generation_s": times[0],
        "seconds_per_generation": sum(rest) / len(rest),
        "best_fitness": final["best_fitness"],
        "best_neurons": final["best_neurons"],
        "best_edges": final["best_edges"],
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--task", default="cartpole")
    parser.add_argument("--generations", type=int, default=5)
    parser.add_argument("--encodings", default="morphonas,neat,hyperneat,direct")
    parser.add_argument("--workers", type=int, default=1)
    parser.add_argument("--seed", type=int, default=1000)
    args = parser.parse_args()
    print(f"{args.task}, population 50, condition C, {args.generations} generations after "
          f"the initial one, workers {args.workers}")  # fmt: skip
    print(f"{'encoding':<10} {'gen 0 (s)':>10} {'s / gen':>9} {'best fit':>9} "
          f"{'neurons':>8} {'edges':>7}")  # fmt: skip
    for encoding in args.encodings.split(","):
        r = bench(encoding, args.task, args.generations, args.workers, args.seed)
        print(f"{r['encoding']:<10} {r['first_generation_s']:>10.2f} "
              f"{r['seconds_per_generation']:>9.2f} {r['best_fitness']:>9.4f} "
              f"{r['best_neurons']:>8d} {r['best_edges']:>7d}", flush=True)  # fmt: skip


if __name__ == "__main__":
    main()
