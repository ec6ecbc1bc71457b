"""Evaluator throughput against the published code, the plain kernel and the gym oracle.

    python benchmarks/bench_evaluator.py [--networks 4]

One *evaluation* (issue 3) = one network x one grid point x 20 episodes (seeds 42..61),
the baseline included: the published code recomputes the frozen baseline for every grid
point, so one of its evaluations costs two 20-episode runs, about 2 x 1.5 s of one core
for a competent 100-neuron CartPole network. Here the 75-point CartPole grid (and the
22-point Acrobot grid) is one ``evaluate`` call per network, the frozen baseline shared.

Measured on competent published networks (../shared/golden: weak networks end their
episodes within a few steps and cost next to nothing), one core. Also printed: the
multiply-adds per second reached (the edges' products the kernel does; and the dense
N x N products the reference's ``W @ x`` does) next to this core's float32 FMA peak, the
plain one-episode kernel and the gym oracle (real gymnasium, the one-vector compiled
controller and the rules' NumPy versions, a step at a time: a correctness oracle, not
the published code) per environment step on the same networks, each network's seconds
with and without the |delta w| sums (with the share of its edges that reach an output), the
profile breakdown of the first network's evaluation (``evaluator_profile.py``: sums, tanh,
plasticity, physics, bookkeeping, what subnormal results cost, what the weights' streaming
from L2 costs the sums, and the roofline line; before them, once, the core's underflow
penalty), and
the peak memory.
"""

from __future__ import annotations

import argparse
import os
import resource
import sys
import time
from pathlib import Path
from typing import NamedTuple

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))
sys.path.insert(0, str(Path(__file__).resolve().parent))
from evaluator_profile import breakdown, print_breakdown, underflow_penalty  # noqa: E402
from golden import load_golden  # noqa: E402
from morphoplast.development.network import Network  # noqa: E402
from morphoplast.evaluation.controller import rows_reaching  # noqa: E402
from morphoplast.evaluation.evaluator import Episodes, Points, evaluate  # noqa: E402
from morphoplast.runs.cli import compose  # noqa: E402
from morphoplast.runs.sweep import sweep_spec  # noqa: E402

SEEDS = tuple(range(42, 62))
PUBLISHED_SECONDS_PER_EVALUATION = 2 * 1.5  # CartPole, competent 100 neurons, baseline again
# issue 14's own measurement of the reference on this measure (2.30 s per network x point,
# beside the project then at 20.2 ms: 114x), against which its 300x target is set
REFERENCE_SECONDS_PER_EVALUATION = 2.30
# the grids of the primary CartPole and the static Acrobot sweeps (conf/study/)
GRIDS = {
    task: sweep_spec(compose("sweep", [f"study={study}"])).points()
    for task, study in (("cartpole", "primary"), ("acrobot", "acrobot_static"))
}
DIMS = {"cartpole": (4, 2), "acrobot": (6, 3)}


def competent_networks(task: str, count: int) -> list[Network]:
    """``count`` networks spread over the competent strata; CartPole: 100 neurons."""
    records = [
        r
        for r in load_golden(f"{task}_networks")
        if r["stratum"] in ("high_mid", "near_perfect", "perfect")
        and (task != "cartpole" or r["n_neurons"] == 100)
    ]
    step = max(1, len(records) // count)
    return [Network.from_record(r, *DIMS[task]) for r in records[::step][:count]]


class Timing(NamedTuple):
    seconds: float  # per network
    steps: float  # environment steps, all networks
    edge_macs: float  # the edges' multiply-adds, all networks
    dense_macs: float  # the reference's dense N x N multiply-adds, all networks
    per_network: list[float]  # each network's seconds


def run(nets, episodes, points, backend, weight_changes=True) -> Timing:
    """Every network's ``evaluate`` on ``points``, timed."""
    steps = edge_macs = dense_macs = 0.0
    per_network = []
    for net in nets:
        start = time.perf_counter()
        ev = evaluate(net, episodes, points, backend, weight_changes)
        per_network.append(time.perf_counter() - start)
        n_steps = float(ev.lengths.sum())
        steps += n_steps
        edge_macs += n_steps * net.thinking_steps * net.pre.size
        dense_macs += n_steps * net.thinking_steps * net.n_neurons**2
    return Timing(sum(per_network) / len(nets), steps, edge_macs, dense_macs, per_network)


def fma_peak_per_core() -> float:
    """float32 multiply-adds per second: two FMA ports x vector lanes x clock."""
    flags, mhz = "", 0.0
    with open("/proc/cpuinfo") as f:
        for line in f:
            if line.startswith("flags") and not flags:
                flags = line
            elif line.startswith("cpu MHz") and not mhz:
                mhz = float(line.split(":")[1])
    lanes = 16 if "avx512f" in flags else 8 if "avx2" in flags else 4
    return 2 * lanes * mhz * 1e6


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--networks", type=int, default=4)
    args = parser.parse_args()
    peak = fma_peak_per_core()
    print(f"machine: {os.cpu_count()} cores; one core used; float32 FMA peak of a core "
          f"~{peak / 1e9:.0f} G multiply-adds/s")  # fmt: skip
    pen = underflow_penalty()  # the core's, not a network's: measured once
    print(f"underflow penalty: a vector multiply-add {pen['normal']:.2f} ns; with one lane's "
          f"product underflowing {pen['underflow']:.2f} ns "
          f"({pen['underflow'] / pen['normal']:.1f}x)")  # fmt: skip
    for task, grid in GRIDS.items():
        nets = competent_networks(task, args.networks)
        episodes = Episodes(task, seeds=SEEDS)
        for backend in ("compiled", "scalar"):  # compile, or load the numba cache
            evaluate(nets[0], Episodes(task, seeds=SEEDS[:1]), Points.one(-0.01, 0.01), backend)
        full = run(nets, episodes, grid, "compiled")
        seconds, steps, edge_macs, dense_macs = full[:4]
        per_second = len(grid) / seconds
        step_rate = steps / (seconds * len(nets))
        sizes = ", ".join(f"{n.n_neurons}/{n.pre.size}/T={n.thinking_steps}" for n in nets)
        print(f"\n{task}: {len(nets)} competent networks (neurons/edges/thinking: {sizes})")
        print(f"  {len(grid)}-point grid x {len(SEEDS)} seeds: {seconds:.2f} s per network, "
              f"{per_second:.1f} evaluations/s per core, {step_rate:,.0f} env steps/s")  # fmt: skip
        if task == "cartpole":
            speedup = per_second * PUBLISHED_SECONDS_PER_EVALUATION
            measured = per_second * REFERENCE_SECONDS_PER_EVALUATION
            print(f"  published code: {1 / PUBLISHED_SECONDS_PER_EVALUATION:.2f} evaluations/s"
                  f" per core (2 x 1.5 s) -> {speedup:.0f}x (issue 3's target 50x); the "
                  f"reference as issue 14 measured it, {REFERENCE_SECONDS_PER_EVALUATION} s: "
                  f"{measured:.0f}x (target 300x; its machine, not this one)")  # fmt: skip
        fitness = run(nets, episodes, grid, "compiled", weight_changes=False)
        kept = [rows_reaching(n.n_neurons, n.post, n.pre, n.outputs)[n.post].mean() for n in nets]
        print(f"  rewards only (GA fitness; the {np.mean(kept):.0%} of the edges that reach an "
              f"output): {len(grid) / fitness.seconds:.1f} evaluations/s per core, "
              f"{seconds / fitness.seconds:.1f}x the full evaluation")  # fmt: skip
        # A network whose every edge reaches an output gains nothing from leaving out the
        # |delta w| sums: its plastic rewards need every edge's trace and update anyway.
        split = zip(full.per_network, fitness.per_network, kept, strict=True)
        parts = ", ".join(f"{a:.2f} / {b:.2f} s ({k:.0%})" for a, b, k in split)
        print(f"  per network, full / rewards only (edges that reach an output): {parts}")
        elapsed = seconds * len(nets)
        print(f"  multiply-adds: {edge_macs / elapsed / 1e9:.2f} G/s on edges, "
              f"{dense_macs / elapsed / 1e9:.2f} G/s dense-equivalent "
              f"({dense_macs / elapsed / peak:.0%} of the FMA peak)")  # fmt: skip
        print_breakdown(breakdown(nets[0], episodes, grid), peak)
        few = Points.grid([-0.01, 0.01], [0.0, 0.01])
        t_scalar, s_scalar = run(nets, episodes, few, "scalar")[:2]
        t_lock, s_lock = run(nets, episodes, few, "compiled")[:2]
        t_gym, s_gym = run(nets[:1], Episodes(task, seeds=SEEDS[:1]), few, "gym")[:2]
        lock_rate = s_lock / (t_lock * len(nets))
        print(f"  per env step, 4 points: lockstep {lock_rate:,.0f}/s; plain kernel "
              f"{s_scalar / (t_scalar * len(nets)):,.0f}/s; gym oracle "
              f"{s_gym / t_gym:,.0f}/s")  # fmt: skip
    peak_mib = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    print(f"\npeak memory: {peak_mib:.0f} MiB")


if __name__ == "__main__":
    main()
