"""Wall time of one full-size CartPole condition-C GA run (50 individuals x 201 generations).

    python benchmarks/bench_campaign.py [--generations 200] [--workers 2] [--seed 1000]

Runs the real campaign code path (toolbox, cache, executor, checkpoints; no MLflow) with a
local process pool. Target: under 10 minutes on 2 cores (the published runs took 6-7
hours each with 8 workers).
"""

from __future__ import annotations

import argparse
import os
import tempfile
import time
from functools import partial
from pathlib import Path

import numpy as np
from morphoplast.evo.algorithm import GASettings, run_ga
from morphoplast.evo.conditions import make_condition
from morphoplast.evo.executors import make_executor
from morphoplast.evo.fitness import FitnessTask, individual_fitness
from morphoplast.evo.toolbox import GenomeShape, make_toolbox

PUBLISHED_SECONDS = 6.5 * 3600  # one run, 8 workers


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--generations", type=int, default=200)
    parser.add_argument("--workers", type=int, default=os.cpu_count())
    parser.add_argument("--seed", type=int, default=1000)
    args = parser.parse_args()
    toolbox = make_toolbox(make_condition("C", "cartpole"), GenomeShape(10, 10))
    settings = GASettings(population=50, generations=args.generations)
    task = FitnessTask("cartpole")
    executor = make_executor("processes", workers=args.workers)
    try:
        executor.map(partial(individual_fitness, task), [])  # start the pool
        executor.map(
            partial(individual_fitness, task),  # warm each worker's numba cache
            [toolbox.individual(np.random.default_rng(0)).to_dict() for _ in range(args.workers)],
        )
        with tempfile.TemporaryDirectory() as tmp:
            t0 = time.perf_counter()
            result = run_ga(
                toolbox,
                settings,
                args.seed,
                partial(executor.map, partial(individual_fitness, task)),
                Path(tmp) / "checkpoint.json",
            )
            seconds = time.perf_counter() - t0
    finally:
        executor.close()
    generations = len(result.history)
    evaluations = sum(h["evaluations"] for h in result.history)
    slots = 50 * generations
    print(f"machine: {os.cpu_count()} cores; {args.workers} worker processes")
    print(f"condition C, CartPole 10x10, population 50, {generations} evaluated generations")
    print(
        f"wall time {seconds:.1f} s ({seconds / 60:.2f} min); target < 600 s for 201 "
        f"generations: {'OK' if seconds * 201 / generations < 600 else 'ABOVE TARGET'}"
    )
    print(
        f"{evaluations} distinct evaluations (of {slots} individual slots; the rest cached): "
        f"{evaluations / seconds:.1f} evaluations/s, {slots / seconds:.1f} individuals/s"
    )
    print(
        f"final best fitness {result.history[-1]['best_fitness']:.4f}, "
        f"eta {result.history[-1]['best_eta']:+.4f}"
    )
    full = seconds * 201 / generations
    print(
        f"published: ~6-7 h per run with 8 workers -> {PUBLISHED_SECONDS / full:.0f}x faster "
        f"here with {args.workers} workers"
    )


if __name__ == "__main__":
    main()
