"""The opt-in fast backend against the exact one: speed and agreement (issue 14).

    python benchmarks/bench_fast.py [--networks 4]

``backend="fast"`` runs the fast form (``evaluation.controller.fast``), which sums each
neuron's inputs in another order with fused multiply-adds and takes a float32 rational
tanh: every state is within a few float32 ulps of the exact one after an iteration, but
an episode can part from the exact one where a state crosses a decision bound. On the
networks whose reference sum is sequential (every competent Acrobot one) it runs the
exact kernels instead, which are faster there (``evaluator.fast_form``); this benchmark
then also times the fast form forced on them ("fast form"), the evidence for that choice.
So, on the competent published networks of bench_evaluator.py (the same grids, the 20
seeds 42..61, one core), per task:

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
from contextlib import contextmanager, nullcontext

import numpy as np
from bench_evaluator import (
    GRIDS,
    REFERENCE_SECONDS_PER_EVALUATION,
    SEEDS,
    competent_networks,
    fma_peak_per_core,
)
from morphoplast.evaluation import evaluator
from morphoplast.evaluation.evaluator import Episodes, Points, evaluate, fast_form


@contextmanager
def fast_form_forced():
    """The fast backend on the fast form whatever the network (``evaluator.fast_form``,
    which ``_run_fast`` reads at each call, answering "fast")."""
    chosen = evaluator.fast_form
    evaluator.fast_form = lambda net: "fast"
    try:
        yield
    finally:
        evaluator.fast_form = chosen


def timed(net, episodes, grid, variant, weight_changes):
    """Best of 2 seconds of one evaluation and its result; variant: "compiled", "fast" (the
    backend) or "fast form" (the backend with the fast form forced)."""
    backend = "compiled" if variant == "compiled" else "fast"
    best, ev = np.inf, None
    with fast_form_forced() if variant == "fast form" else nullcontext():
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
        forms = sorted({fast_form(net) for net in nets})
        variants = ["compiled", "fast"] + (["fast form"] if "lanes" in forms else [])
        for variant in variants:  # compile, or load the numba cache
            timed(nets[0], Episodes(task, seeds=SEEDS[:1]), Points.one(-0.01, 0.01), variant, True)
        runs = " and ".join({"fast": "fast", "lanes": "exact (lanes)"}[f] for f in forms)
        print(f"\n{task}: {len(nets)} competent networks, {len(grid)}-point grid x "
              f"{len(SEEDS)} seeds; the fast backend runs the {runs} form")  # fmt: skip
        for weight_changes, label in ((True, "full evaluation"), (False, "rewards only")):
            seconds = dict.fromkeys(variants, 0.0)
            macs = dict.fromkeys(variants, 0.0)  # the sums' edge multiply-adds, E x T x steps
            rewards = {v: [] for v in variants}
            for net in nets:
                for variant in variants:
                    t, ev = timed(net, episodes, grid, variant, weight_changes)
                    seconds[variant] += t / len(nets)
                    macs[variant] += net.n_edges * net.thinking_steps * np.nansum(ev.lengths)
                    rewards[variant].append(ev.rewards)
            rate = {v: len(grid) / s for v, s in seconds.items()}
            ref = REFERENCE_SECONDS_PER_EVALUATION
            print(f"  {label}: compiled {seconds['compiled']:.2f} s per network "
                  f"({rate['compiled']:.1f} evaluations/s)")  # fmt: skip
            for variant in variants[1:]:
                line = (f"    {variant}: {seconds[variant]:.2f} s ({rate[variant]:.1f}/s), "
                        f"{seconds['compiled'] / seconds[variant]:.2f}x compiled")  # fmt: skip
                if task == "cartpole" and weight_changes:
                    line += (f"; {rate[variant] * ref:.0f}x issue 14's reference (compiled "
                             f"{rate['compiled'] * ref:.0f}x)")  # fmt: skip
                print(line)
            if not weight_changes:
                continue
            peak = fma_peak_per_core()
            rates = {v: macs[v] / (seconds[v] * len(nets)) for v in variants}
            each = ", ".join(f"{v} {r / 1e9:.2f} G/s ({r / peak:.1%})" for v, r in rates.items())
            print(f"  roofline: edge multiply-adds of the sums per second against the "
                  f"{peak / 1e9:.0f} G/s FMA peak: {each}")  # fmt: skip
            exact = np.stack(rewards["compiled"])
            for variant in variants[1:]:
                other = np.stack(rewards[variant])
                d = np.abs(exact - other)
                point_d = np.abs(exact.mean(axis=2) - other.mean(axis=2))
                print(f"  agreement of {variant} over {exact.size} episodes: "
                      f"{np.mean(d == 0):.2%} the exact reward; |difference| mean "
                      f"{d.mean():.2f}, largest {d.max():.0f}; 20-episode mean reward of a "
                      f"(network, point): largest |difference| {point_d.max():.2f}, "
                      f"{np.mean(point_d == 0):.1%} equal")  # fmt: skip


if __name__ == "__main__":
    main()
