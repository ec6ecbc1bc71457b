"""Wall time of full-size condition-C campaigns, and the eta-sign finding they give.

    python benchmarks/bench_campaign.py [--task cartpole|acrobot] [--runs 30]
                                        [--ties reference,stable] [--generations 200]
                                        [--workers 2]

For each tie order, runs condition C (CartPole 10x10 or Acrobot 20x20) for seeds 1000..
(50 individuals x 201 generations), configured as ``morphoplast campaign`` configures
it, through the real campaign code path (toolbox, cache, executor, checkpoints; no
MLflow) with a local process pool, and prints the wall time and the paper's eta-sign
statistics: how many final best etas are negative (binomial sign test), their median,
and in how many runs the best eta's sign changed after the top fitness was first
reached. The published 30 CartPole runs give 21/30 negative (p = 0.043), median -0.117,
11 sign changes; each took 6-7 hours with 8 workers.
``--runs 1`` times a single run.

Each run checkpoints under ``--out`` (default ``outputs/bench_campaign/<task>/<ties>/
<seed>.json``), so an interrupted benchmark resumes where it stopped; a run's wall time
is the sum of its generations' evaluation seconds (breeding is microseconds), so resumed
runs are timed too.
"""

from __future__ import annotations

import argparse
import os
import time
from functools import partial
from pathlib import Path

import numpy as np
from morphoplast.evo.algorithm import run_ga
from morphoplast.evo.executors import make_executor
from morphoplast.evo.fitness import individual_fitness
from morphoplast.evo.toolbox import make_toolbox
from morphoplast.runs.campaign import RunSpec, campaign_specs
from morphoplast.runs.cli import compose
from morphoplast.runs.compare import sign_changed_after_top, sign_flipped_after_top, sign_test

PUBLISHED_SECONDS = 6.5 * 3600  # one run, 8 workers


TASKS = ("cartpole", "acrobot")  # campaign presets: CartPole 10x10, static Acrobot 20x20


def condition_c(task: str, ties: str = "reference", generations: int = 200) -> RunSpec:
    """Condition C of ``morphoplast campaign campaign=<task>``, as that command builds it."""
    overrides = [f"campaign={task}", "conditions=[C]", "seeds=[1000]"]
    overrides += [f"ga.generations={generations}", f"ga.ties={ties}"]
    (spec,) = campaign_specs(compose("campaign", overrides))
    return spec


def run_campaign(seeds, spec: RunSpec, executor, out: Path):
    """The histories of every run and their total wall time (evaluation seconds)."""
    toolbox = make_toolbox(spec.condition, spec.shape, spec.operators)
    evaluate_many = partial(executor.map, partial(individual_fitness, spec.task))
    out = out / spec.task.task / spec.ga.ties
    out.mkdir(parents=True, exist_ok=True)
    histories = []
    for seed in seeds:
        t0 = time.perf_counter()
        result = run_ga(toolbox, spec.ga, seed, evaluate_many, out / f"{seed}.json")
        histories.append(result.history)
        seconds = sum(g["eval_seconds"] for g in result.history)
        print(
            f"  {spec.ga.ties} seed {seed}: {seconds:.0f} s, final best eta "
            f"{result.history[-1]['best_eta']:+.4f} ({time.perf_counter() - t0:.0f} s now)",
            flush=True,
        )
    return histories, sum(g["eval_seconds"] for h in histories for g in h)


def report(task: str, ties: str, histories: list, seconds: float, workers: int) -> None:
    n, generations = len(histories), len(histories[0])
    final_eta = np.array([h[-1]["best_eta"] for h in histories])
    evaluations = sum(g["evaluations"] for h in histories for g in h)
    curves = [
        (np.array([g["best_fitness"] for g in h]), np.array([g["best_eta"] for g in h]))
        for h in histories
    ]
    changed = sum(sign_changed_after_top(f, e) for f, e in curves)
    flipped = sum(sign_flipped_after_top(f, e) for f, e in curves)
    test = sign_test(final_eta)
    per_run = seconds / n
    print(f"\nties={ties}: {n} runs x {generations} generations in {seconds:.0f} s")
    published = (
        f"; published ~6.5 h per run on 8 workers: "
        f"{PUBLISHED_SECONDS / (per_run * 201 / generations):.0f}x"
        if task == "cartpole"
        else ""
    )
    print(
        f"  {per_run:.1f} s per run on {workers} workers ({evaluations / seconds:.0f} "
        f"distinct evaluations/s){published}"
    )
    print(
        f"  final best eta: {test['negative']}/{test['negative'] + test['positive']} negative "
        f"(binomial p = {test['p']:.3g}), median {np.median(final_eta):+.4f}; "
        f"after the top fitness was first reached, the final sign differs in {changed}/{n} "
        f"runs (published: 11/30) and the sign flipped at some point in {flipped}/{n}"
    )


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--task", choices=TASKS, default="cartpole")
    parser.add_argument("--runs", type=int, default=30)
    parser.add_argument("--ties", default="reference,stable")
    parser.add_argument("--generations", type=int, default=200)
    parser.add_argument("--workers", type=int, default=os.cpu_count())
    parser.add_argument("--out", type=Path, default=Path("outputs/bench_campaign"))
    args = parser.parse_args()
    seeds = range(1000, 1000 + args.runs)
    executor = make_executor("processes", workers=args.workers)
    warm = condition_c(args.task)
    print(f"machine: {os.cpu_count()} cores; {args.workers} worker processes")
    print(
        f"condition C, {args.task} {warm.shape.size_x}x{warm.shape.size_y}, population "
        f"{warm.ga.population}, seeds {seeds[0]}..{seeds[-1]}"
    )
    try:
        toolbox = make_toolbox(warm.condition, warm.shape, warm.operators)
        executor.map(  # start the pool and warm each worker's numba cache
            partial(individual_fitness, warm.task),
            [toolbox.individual(np.random.default_rng(0)).to_dict() for _ in range(args.workers)],
        )
        for ties in args.ties.split(","):
            spec = condition_c(args.task, ties, args.generations)
            histories, seconds = run_campaign(seeds, spec, executor, args.out)
            report(args.task, ties, histories, seconds, args.workers)
    finally:
        executor.close()


if __name__ == "__main__":
    main()
