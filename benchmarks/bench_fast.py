"""The opt-in fast backend against the exact one: speed and agreement (issue 14).

    python benchmarks/bench_fast.py [--networks 4]

``backend="fast"`` (``evaluation.controller.fast``) sums each neuron's inputs in another
order with fused multiply-adds and takes a float32 rational tanh: every state is within
a few float32 ulps of the exact one after an iteration, but an episode can part from the
exact one where a state crosses a decision bound. So, on the competent published networks
of bench_evaluator.py (the same grids, the 20 seeds 42..61, one core), per task:

* seconds per network, exact ("compiled") and fast, alternating, best of 2: the ratio,
  for the full evaluation (|delta w| sums included) and for rewards only (GA fitness);
* the roofline line of the full evaluation: the sums' edge multiply-adds (E x T x
  environment steps) per second, each backend, against the core's float32 FMA peak;
* agreement over every (network, point, seed) episode: the share with the exact reward,
  the mean and largest |reward difference|, and per (network, point) the largest
  difference of the 20-episode mean reward (what a sweep row reports).
"""

from __future__ import annotations

import argparse
import time

import numpy as np
from bench_evaluator import (
    GRIDS,
    REFERENCE_SECONDS_PER_EVALUATION,
    SEEDS,
    competent_networks,
    fma_peak_per_core,
)
from morphoplast.evaluation.evaluator import Episodes, Points, evaluate


def timed(net, episodes, grid, backend, weight_changes):
    best, ev = np.inf, None
    for _ in range(2):
        t0 = time.perf_counter()
        ev = evaluate(net, episodes, grid, backend, weight_changes)
        best = min(best, time.perf_counter() - t0)
    return best, ev


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--networks", type=int, default=4)
    args = parser.parse_args()
    for task, grid in GRIDS.items():
        nets = competent_networks(task, args.networks)
        episodes = Episodes(task, seeds=SEEDS)
        for backend in ("compiled", "fast"):  # compile, or load the numba cache
            evaluate(nets[0], Episodes(task, seeds=SEEDS[:1]), Points.one(-0.01, 0.01), backend)
        print(f"\n{task}: {len(nets)} competent networks, {len(grid)}-point grid x "
              f"{len(SEEDS)} seeds")  # fmt: skip
        for weight_changes, label in ((True, "full evaluation"), (False, "rewards only")):
            seconds = {"compiled": 0.0, "fast": 0.0}
            macs = {"compiled": 0.0, "fast": 0.0}  # the sums' edge multiply-adds, E x T x steps
            exact, fast = [], []
            for net in nets:
                for backend in seconds:
                    t, ev = timed(net, episodes, grid, backend, weight_changes)
                    seconds[backend] += t / len(nets)
                    macs[backend] += net.n_edges * net.thinking_steps * np.nansum(ev.lengths)
                    (exact if backend == "compiled" else fast).append(ev.rewards)
            rate = {b: len(grid) / s for b, s in seconds.items()}
            line = (f"  {label}: compiled {seconds['compiled']:.2f} s, fast "
                    f"{seconds['fast']:.2f} s per network -> {rate['fast']:.1f} "
                    f"evaluations/s, {seconds['compiled'] / seconds['fast']:.2f}x")  # fmt: skip
            if task == "cartpole" and weight_changes:
                line += (f"; {rate['fast'] * REFERENCE_SECONDS_PER_EVALUATION:.0f}x issue 14's "
                         f"reference (compiled {rate['compiled'] * 2.30:.0f}x)")  # fmt: skip
            print(line)
            if weight_changes:
                peak = fma_peak_per_core()
                rates = {b: macs[b] / (seconds[b] * len(nets)) for b in seconds}
                print(f"  roofline: edge multiply-adds of the sums, compiled "
                      f"{rates['compiled'] / 1e9:.2f} G/s ({rates['compiled'] / peak:.1%} of the "
                      f"{peak / 1e9:.0f} G/s FMA peak), fast {rates['fast'] / 1e9:.2f} G/s "
                      f"({rates['fast'] / peak:.1%})")  # fmt: skip
                e, f = np.stack(exact), np.stack(fast)
                d = np.abs(e - f)
                point_d = np.abs(e.mean(axis=2) - f.mean(axis=2))
                print(f"  agreement over {e.size} episodes: {np.mean(d == 0):.2%} the exact "
                      f"reward; |difference| mean {d.mean():.2f}, largest {d.max():.0f}; "
                      f"20-episode mean reward of a (network, point): largest |difference| "
                      f"{point_d.max():.2f}, {np.mean(point_d == 0):.1%} equal")  # fmt: skip


if __name__ == "__main__":
    main()
