"""Cost per evaluation of each plasticity rule relative to the published ``hebbian_decay``.

    python benchmarks/bench_rules.py [--networks 3] [--repeat 2]

One evaluation = one network x one grid point x 20 episodes (seeds 42..61). Each rule
runs the same 12 plastic points (eta x decay of the primary grid's nonzero corner) on the
same competent 100-neuron CartPole networks of ../shared/golden; the published rule on
its own compiled path (``rule=None``), the others on the general lockstep kernel
(``evaluation.rollout_rules``). Compilation is done before timing. Targets (issue 12):
<= 1.5x for the pointwise rules (abcd, oja, morphogen_signed, w_max), <= 2x for
modulated. Note the episode lengths differ between rules (plasticity changes behaviour),
so the time is also reported per environment step, the fairer ratio. Times are the
process's CPU time (``time.process_time``: one thread), so other load on the machine does
not inflate them; the rules are timed round robin (best of ``--repeat`` rounds), so a
slow spell of the machine falls on every rule alike.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))
from golden import load_golden  # noqa: E402
from morphoplast.development.network import Network  # noqa: E402
from morphoplast.evaluation.evaluator import Episodes, Points, evaluate  # noqa: E402

SEEDS = tuple(range(42, 62))
ETAS = [-0.05, -0.01, 0.01, 0.05]
DECAYS = [0.0, 0.01, 0.1]
CASES = [  # (label, rule, named parameters, target ratio)
    ("hebbian_decay", "hebbian_decay", {}, 1.0),
    ("abcd", "abcd", {"A": 1.0, "B": 0.02, "C": -0.02, "D": 0.001}, 1.5),
    ("oja", "oja", {}, 1.5),
    ("hebbian_decay+w_max", "hebbian_decay", {"w_max": 2.0}, 1.5),
    ("morphogen_signed", "morphogen_signed", {"g0": 1.0, "g1": -1.0, "g2": 0.5}, 1.5),
    ("modulated(reward)", "modulated", {"tau": 5.0, "beta": 0.1, "neuron": 0.0}, 2.0),
    ("modulated(neuron)", "modulated", {"tau": 5.0, "neuron": 1.0}, 2.0),
]


def networks(count: int) -> list[Network]:
    records = [
        r
        for r in load_golden("cartpole_networks")
        if r["stratum"] in ("high_mid", "near_perfect", "perfect") and r["n_neurons"] == 100
    ]
    step = max(1, len(records) // count)
    rng = np.random.default_rng(0)
    nets = [Network.from_record(r, 4, 2) for r in records[::step][:count]]
    return [n.with_dominant(rng.integers(0, 3, n.n_neurons)) for n in nets]


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--networks", type=int, default=3)
    ap.add_argument("--repeat", type=int, default=4)
    args = ap.parse_args()
    nets = networks(args.networks)
    grid = Points.grid(ETAS, DECAYS)
    runs = {}
    for label, rule, params, _target in CASES:
        points = Points(grid.eta, grid.decay, grid.protocol, params or None)
        episodes = Episodes("cartpole", SEEDS, rule=rule)
        evaluate(nets[0], episodes, Points([0.01], [0.0], [0], params or None))  # compile
        runs[label] = (episodes, points)
    best = dict.fromkeys(runs, np.inf)
    steps = {}
    for _ in range(args.repeat):  # round robin: a slow spell of the machine hits every rule
        for label, (episodes, points) in runs.items():
            t0 = time.process_time()
            steps[label] = 0
            for net in nets:
                steps[label] += int(evaluate(net, episodes, points).lengths.sum())
            best[label] = min(best[label], time.process_time() - t0)
    results = {
        label: (best[label] / (len(nets) * len(points)), best[label] / steps[label], target)
        for label, _rule, _params, target in CASES
    }
    base_eval, base_step, _ = results["hebbian_decay"]
    print(f"{len(nets)} networks x {len(grid)} points x {len(SEEDS)} episodes, best of "
          f"{args.repeat}")  # fmt: skip
    print(f"{'rule':22s} {'ms/eval':>9s} {'x eval':>7s} {'us/step':>8s} {'x step':>7s} target")
    for label, (per_eval, per_step, target) in results.items():
        r_eval, r_step = per_eval / base_eval, per_step / base_step
        ok = "ok" if r_step <= target else "OVER"
        print(f"{label:22s} {per_eval * 1e3:9.2f} {r_eval:7.2f} {per_step * 1e6:8.2f} "
              f"{r_step:7.2f} <= {target} {ok}")  # fmt: skip


if __name__ == "__main__":
    main()
