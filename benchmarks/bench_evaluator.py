"""Evaluator throughput: the lockstep kernel against the plain kernel and the gym oracle.

    python benchmarks/bench_evaluator.py [--networks 3]

One evaluation = one network x the primary 75-point (eta, lambda) grid x 20 reset seeds,
the unit of a sweep job and (with one point) of a GA fitness. Measured on competent
published networks (../shared/golden; weak networks end their episodes in a few steps
and cost next to nothing), for CartPole and Acrobot, through ``evaluate`` itself. The
gym oracle (real gymnasium + the NumPy controller, the published code's arithmetic) is
timed on one episode per network and point, so the three are compared per environment
step on the same networks. (The oracle emulates OpenBLAS's summation order in NumPy,
which is slow for 400 neurons; it is a correctness oracle, not the published code.)
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))
from golden import load_golden  # noqa: E402
from morphoplast.development.network import Network  # noqa: E402
from morphoplast.evaluation.evaluator import Episodes, Points, evaluate  # noqa: E402

ETAS = (-0.05, -0.04, -0.03, -0.025, -0.02, -0.015, -0.01, -0.005, 0.0, 0.005, 0.01,
        0.015, 0.02, 0.03, 0.05)  # fmt: skip
DECAYS = (0.0, 1e-5, 1e-4, 1e-3, 1e-2)
SEEDS = tuple(range(42, 62))


def competent_networks(task: str, count: int) -> list[Network]:
    name, dims = (
        ("cartpole_networks", (4, 2)) if task == "cartpole" else ("acrobot_networks", (6, 3))
    )
    records = [
        r for r in load_golden(name) if r["stratum"] in ("high_mid", "near_perfect", "perfect")
    ]
    step = max(1, len(records) // count)
    return [Network.from_record(r, *dims) for r in records[::step][:count]]


def timed(nets, episodes, points, backend):
    """(seconds per network, environment steps per second over all episodes)."""
    start = time.perf_counter()
    steps = sum(float(evaluate(n, episodes, points, backend).lengths.sum()) for n in nets)
    elapsed = time.perf_counter() - start
    return elapsed / len(nets), steps / elapsed


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--networks", type=int, default=3)
    args = parser.parse_args()
    print(f"cores: {os.cpu_count()}; one evaluation = {len(ETAS) * len(DECAYS)} points x "
          f"{len(SEEDS)} seeds; one core")  # fmt: skip
    grid = Points.grid(ETAS, DECAYS)
    for task in ("cartpole", "acrobot"):
        nets = competent_networks(task, args.networks)
        episodes = Episodes(task, seeds=SEEDS)
        evaluate(nets[0], episodes, Points.one(-0.01, 0.01))  # compile / load the cache
        evaluate(nets[0], episodes, Points.one(-0.01, 0.01), "scalar")
        lockstep, lockstep_rate = timed(nets, episodes, grid, "compiled")
        _, scalar_rate = timed(nets, episodes, Points.grid(ETAS[::3], DECAYS), "scalar")
        one_seed = Episodes(task, seeds=SEEDS[:1])
        _, gym_rate = timed(nets, one_seed, Points.grid([0.0, -0.01], [0.01]), "gym")
        sizes = ", ".join(f"{n.n_neurons}/{n.pre.size}" for n in nets)
        print(f"\n{task}: {len(nets)} competent networks (neurons/edges: {sizes})")
        print(f"  lockstep kernel  {lockstep * 1e3:9.1f} ms per evaluation  "
              f"{lockstep_rate:12,.0f} env steps/s")  # fmt: skip
        print(f"  plain kernel     {scalar_rate:12,.0f} env steps/s   "
              f"lockstep is {lockstep_rate / scalar_rate:5.1f}x")  # fmt: skip
        print(f"  gym oracle       {gym_rate:12,.0f} env steps/s   "
              f"lockstep is {lockstep_rate / gym_rate:7.0f}x")  # fmt: skip


if __name__ == "__main__":
    np.seterr(all="ignore")
    main()
