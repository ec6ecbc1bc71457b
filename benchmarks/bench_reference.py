"""The published reference's own sweep job beside the project's evaluator, in one process.

    python benchmarks/bench_reference.py --reference PATH/TO/MorphoNAS-PL/code
                                         [--networks 2] [--points 3] [--genomes 100]
                                         [--tasks cartpole acrobot development]

PATH is the published repository's ``code`` directory (the one holding ``MorphoNAS`` and
``MorphoNAS_PL``); it needs torch, gymnasium, networkx and scipy in this interpreter. No
reference code lives here: it is imported from PATH and called as its sweeps call it.

Per task, on the same competent networks (``bench_evaluator.competent_networks``: CartPole
100-neuron, Acrobot 400-neuron, strata high_mid / near_perfect / perfect):

- the reference: the published per-(network, eta, decay) sweep job, one call per point
  (CartPole ``MorphoNAS_PL.experimentB0_5_natural.run_grid_evaluation``, Acrobot
  ``MorphoNAS_PL.experiment_acrobot.run_grid_evaluation``), with its defaults: it grows
  the network from the genome, then runs 20 frozen and 20 plastic episodes on seeds
  42..61, every call, as the published sweeps paid per point. ``--points`` points with
  eta != 0 are taken, spread evenly, from the reference's own published grid
  (``generate_grid``). Seconds per (network x point); and the development share
  (``Grid(genome).run_simulation(); get_graph()`` timed apart on the same genome);
- the project: ``evaluate`` of the same networks over the task's whole grid
  (``GRIDS[task]``, 20 seeds, the frozen baseline shared), kernels warmed first;
  seconds per (network x point) = elapsed / grid size;
- the ratio, next to the issue's target (300x on both tasks), and whether the reference's
  per-episode rewards (plastic and frozen) equal the project's for the same point.

And development (``--tasks development``, in the default): the reference's growth of the
first ``--genomes`` valid published CartPole pool genomes (``bench_development``'s), timed
per genome, against ``morphoplast develop``'s marginal time per genome on
``--command-genomes`` such lines (issue 14's measure; target 200x).

Run it on one core, e.g. ``taskset -c 0 python benchmarks/bench_reference.py ...``;
``MORPHOPLAST_AOT=0`` times the project on numba's JIT where ``morphoplast compile`` has
built its kernels.
"""

from __future__ import annotations

import argparse
import importlib
import json
import os
import sys
import time
import warnings
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))
sys.path.insert(0, str(Path(__file__).resolve().parent))
from bench_development import command_times, valid_pool_genomes  # noqa: E402
from bench_evaluator import DIMS, GRIDS, SEEDS, competent_networks  # noqa: E402
from golden import load_golden  # noqa: E402
from morphoplast import _jit  # noqa: E402
from morphoplast.development import Genome, grow_network  # noqa: E402
from morphoplast.development.network import Network  # noqa: E402
from morphoplast.evaluation.evaluator import Episodes, Points, evaluate  # noqa: E402

# the published sweep module of each task (its run_grid_evaluation is the per-point job)
SWEEP_MODULES = {
    "cartpole": "MorphoNAS_PL.experimentB0_5_natural",
    "acrobot": "MorphoNAS_PL.experiment_acrobot",
}
TARGET = 300.0  # the target speed-up, both tasks


def golden_record(task: str, net: Network) -> dict:
    """The golden record (with its published genome) of a network from competent_networks:
    the one whose neurons and edges (ids, weights) are the network's."""
    for rec in load_golden(f"{task}_networks"):
        if rec["n_neurons"] != net.n_neurons or rec["n_edges"] != net.n_edges:
            continue
        other = Network.from_record(rec, *DIMS[task])
        if all(np.array_equal(getattr(other, f), getattr(net, f))
               for f in ("neuron_ids", "pre", "post", "weight", "inputs", "outputs")):  # fmt: skip
            return rec
    raise LookupError(f"no golden {task} record has this {net.n_neurons}-neuron network")


def spread(items: list, k: int) -> list:
    """``k`` items spread evenly over ``items`` (first and last included)."""
    if k >= len(items):
        return list(items)
    return [items[i] for i in np.linspace(0, len(items) - 1, k).round().astype(int)]


def point_index(grid: Points, eta: float, decay: float) -> int:
    """Row of (eta, decay) in the project's grid (same published values)."""
    hit = np.flatnonzero(np.isclose(grid.eta, eta, rtol=0, atol=1e-15)
                         & np.isclose(grid.decay, decay, rtol=0, atol=1e-15))  # fmt: skip
    if hit.size != 1:
        raise LookupError(f"(eta={eta}, decay={decay}) is not one point of the project's grid")
    return int(hit[0])


def reference_growth(genome_cls, grid_cls, genome_dict: dict):
    """(grid, graph): the reference's development of one genome (what each job call
    repeats)."""
    grid = grid_cls(genome_cls.from_dict(genome_dict))
    grid.run_simulation(verbose=False)
    return grid, grid.get_graph()


def time_development(genome_cls, grid_cls, genome_dict: dict) -> float:
    """Seconds of ``reference_growth``."""
    start = time.perf_counter()
    reference_growth(genome_cls, grid_cls, genome_dict)
    return time.perf_counter() - start


def time_project(task: str, nets: list[Network], grid: Points, weight_changes: bool = True):
    """The project's evaluations of ``nets`` over ``grid``, and the seconds per (network x
    point) of each; its kernels warmed first (compiled, or loaded from a cache or build)."""
    warm_up = Episodes(task, seeds=SEEDS[:1])
    evaluate(nets[0], warm_up, Points.one(-0.01, 0.01), "compiled", weight_changes)
    episodes = Episodes(task, seeds=SEEDS)
    evaluations, seconds = [], []
    for net in nets:
        start = time.perf_counter()
        evaluations.append(evaluate(net, episodes, grid, "compiled", weight_changes))
        seconds.append((time.perf_counter() - start) / len(grid))
    return evaluations, seconds


def bench_task(task: str, args) -> None:
    module = importlib.import_module(SWEEP_MODULES[task])
    genome_cls = importlib.import_module("MorphoNAS.genome").Genome
    grid_cls = importlib.import_module("MorphoNAS.grid").Grid
    grid = GRIDS[task]
    nets = competent_networks(task, args.networks)
    records = [golden_record(task, n) for n in nets]
    published = [(float(p.eta), float(p.decay)) for p in module.generate_grid()]
    chosen = spread([p for p in published if p[0] != 0.0], args.points)
    sizes = ", ".join(
        f"#{r['network_id']} {r['stratum']} {n.n_neurons}/{n.n_edges}/T={n.thinking_steps}"
        for r, n in zip(records, nets, strict=True)
    )
    print(f"\n{task}: {len(nets)} networks (id stratum neurons/edges/thinking: {sizes})")
    print(f"  reference job: {SWEEP_MODULES[task]}.run_grid_evaluation, {len(chosen)} of its "
          f"{len(published)} published points: "
          + ", ".join(f"({e:g}, {d:g})" for e, d in chosen))  # fmt: skip

    # warm the reference (torch's first calls, gymnasium's registry): one 1-episode call
    first = genome_cls.from_dict(records[0]["genome"])
    module.run_grid_evaluation(genome=first, metadata={}, eta=chosen[0][0], decay=chosen[0][1],
                               rollouts=1)  # fmt: skip
    ref_seconds, dev_seconds, ref_results = [], [], {}
    for rec in records:
        dev_seconds.append(time_development(genome_cls, grid_cls, rec["genome"]))
        meta = {"network_id": rec["network_id"], "stratum": rec["stratum"]}
        for eta, decay in chosen:
            start = time.perf_counter()
            out = module.run_grid_evaluation(
                genome=genome_cls.from_dict(rec["genome"]), metadata=meta, eta=eta, decay=decay
            )
            elapsed = time.perf_counter() - start
            ref_seconds.append(elapsed)
            ref_results[rec["network_id"], eta, decay] = out
            print(f"    ref #{rec['network_id']} ({eta:g}, {decay:g}): {elapsed:.2f} s, mean "
                  f"reward frozen {out['baseline']['avg_reward']:.1f} plastic "
                  f"{out['plastic']['avg_reward']:.1f}", flush=True)  # fmt: skip

    evaluations, project_seconds = time_project(task, nets, grid)
    rewards_only, rewards_only_seconds = time_project(task, nets, grid, weight_changes=False)
    built = bool(_jit.aot_table())
    if built:  # the same on numba's JIT too
        os.environ[_jit.DISABLE_ENV] = "0"
        _jit.forget_build()
        try:
            jit_seconds = time_project(task, nets, grid)[1]
        finally:
            del os.environ[_jit.DISABLE_ENV]
            _jit.forget_build()

    # the reference's rewards against the project's, point by point, episode by episode
    same_plastic = same_frozen = total = 0
    for rec, ev in zip(records, evaluations, strict=True):
        frozen_row = point_index(grid, 0.0, 0.0)
        for eta, decay in chosen:
            out = ref_results[rec["network_id"], eta, decay]
            row = point_index(grid, eta, decay)
            total += 1
            same_plastic += out["plastic"]["rewards"] == ev.rewards[row].tolist()
            same_frozen += out["baseline"]["rewards"] == ev.rewards[frozen_row].tolist()
            if out["plastic"]["rewards"] != ev.rewards[row].tolist():
                diff = np.flatnonzero(np.array(out["plastic"]["rewards"]) != ev.rewards[row])
                print(f"    MISMATCH #{rec['network_id']} ({eta:g}, {decay:g}) plastic, "
                      f"episodes {diff.tolist()}: reference "
                      f"{np.array(out['plastic']['rewards'])[diff].tolist()} project "
                      f"{ev.rewards[row][diff].tolist()}")  # fmt: skip

    ref_mean = float(np.mean(ref_seconds))
    dev_mean = float(np.mean(dev_seconds))
    proj_mean = float(np.mean(project_seconds))
    ratio = ref_mean / proj_mean
    print(f"  reference: {ref_mean:.2f} s per (network x point) (mean of {len(ref_seconds)} "
          f"calls; min {min(ref_seconds):.2f}, max {max(ref_seconds):.2f}); of which "
          f"development ~{dev_mean:.2f} s ({dev_mean / ref_mean:.0%}), the rest "
          f"(diameter, propagators, 20 frozen + 20 plastic episodes) "
          f"~{ref_mean - dev_mean:.2f} s")  # fmt: skip
    per_network = ", ".join(f"{s * len(grid):.3f} s" for s in project_seconds)
    kernels = "built ahead of time" if built else "numba's JIT"
    print(f"  project:   {proj_mean * 1e3:.2f} ms per (network x point) ({len(grid)}-point "
          f"grid, {len(SEEDS)} seeds, baseline shared, kernels {kernels}; per network "
          f"{per_network})")  # fmt: skip
    print(f"  ratio:     {ratio:.0f}x  (issue target >= {TARGET:.0f}x: "
          f"{'met' if ratio >= TARGET else 'NOT met'})")  # fmt: skip
    fast_mean = float(np.mean(rewards_only_seconds))
    pairs = zip(evaluations, rewards_only, strict=True)
    same = all(np.array_equal(a.rewards, b.rewards) for a, b in pairs)
    print(f"  rewards only (weight_changes=false, as GA fitness and the Acrobot studies run; "
          f"the reference's job sums the |dw| regardless): {fast_mean * 1e3:.2f} ms per "
          f"(network x point), {ref_mean / fast_mean:.0f}x, the same rewards: {same}")  # fmt: skip
    if built:
        jit_mean = float(np.mean(jit_seconds))
        print(f"  on numba's JIT: {jit_mean * 1e3:.2f} ms per (network x point), "
              f"{ref_mean / jit_mean:.0f}x")  # fmt: skip
    print(f"  rewards:   plastic episodes equal for {same_plastic}/{total} points, frozen "
          f"baseline equal for {same_frozen}/{total} (per-episode, all 20 seeds)")  # fmt: skip


def bench_development(args) -> None:
    """The reference's growth of the first valid published CartPole pool genomes, against
    ``morphoplast develop``'s marginal time per genome on such lines (issue 14's measure).
    Timed twice on the reference's side: the growth alone, and with its propagator (its
    ``create_propagator``: the diameter and thinking time ``develop`` writes too)."""
    genome_cls = importlib.import_module("MorphoNAS.genome").Genome
    grid_cls = importlib.import_module("MorphoNAS.grid").Grid
    create_propagator = importlib.import_module(SWEEP_MODULES["cartpole"]).create_propagator
    lines = valid_pool_genomes(args.genomes)
    grown, ready, same = [], [], 0
    for line in lines:
        genome = json.loads(line)
        start = time.perf_counter()
        grid, graph = reference_growth(genome_cls, grid_cls, genome)
        grown.append(time.perf_counter() - start)
        propagator = create_propagator(grid)
        ready.append(time.perf_counter() - start)
        ours = grow_network(Genome.from_dict(genome), *DIMS["cartpole"])
        same += (graph.number_of_nodes(), graph.number_of_edges(),
                 propagator.network_thinking_time) == (ours.n_neurons, ours.n_edges,
                                                       ours.thinking_steps)  # fmt: skip
    start_up, marginal_ms = command_times(args.command_genomes)
    print(f"\ndevelopment, the first {len(lines)} valid CartPole pool genomes (the reference's "
          f"neurons, edges and thinking time are the project's for {same}/{len(lines)}); "
          f"morphoplast develop {marginal_ms:.2f} ms per genome marginal on "
          f"{args.command_genomes} lines (start-up {start_up:.2f} s)")  # fmt: skip
    for what, seconds in (("Grid, run_simulation, get_graph", grown),
                          ("and create_propagator (diameter, thinking time)", ready)):  # fmt: skip
        ref_ms = float(np.mean(seconds)) * 1e3
        ratio = ref_ms / marginal_ms
        print(f"  reference {ref_ms:6.1f} ms per genome ({what}): {ratio:.0f}x "
              f"(issue target >= 200x: {'met' if ratio >= 200 else 'NOT met'})")  # fmt: skip


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--reference", required=True, type=Path,
                        help="the published repository's code/ directory")  # fmt: skip
    parser.add_argument("--networks", type=int, default=2)
    parser.add_argument("--points", type=int, default=3)
    parser.add_argument("--tasks", nargs="+", default=[*SWEEP_MODULES, "development"],
                        choices=[*SWEEP_MODULES, "development"])  # fmt: skip
    parser.add_argument("--genomes", type=int, default=100,
                        help="pool genomes the reference develops")  # fmt: skip
    parser.add_argument("--command-genomes", type=int, default=2000,
                        help="lines of the project's develop command")  # fmt: skip
    args = parser.parse_args()
    code = args.reference.resolve()
    if not (code / "MorphoNAS").is_dir() or not (code / "MorphoNAS_PL").is_dir():
        parser.error(f"{code} holds no MorphoNAS/ and MorphoNAS_PL/")
    sys.path.insert(0, str(code))
    warnings.filterwarnings("ignore", module="gymnasium")
    try:
        import torch
    except ImportError:
        parser.error("the reference needs torch in this interpreter (pip install torch)")

    cores = len(os.sched_getaffinity(0))
    print(f"reference: {code}; torch {torch.__version__}, {torch.get_num_threads()} thread(s); "
          f"this process may use {cores} core(s)")  # fmt: skip
    start = time.perf_counter()
    for task in args.tasks:
        if task == "development":
            bench_development(args)
        else:
            bench_task(task, args)
    print(f"\ntotal {time.perf_counter() - start:.0f} s")


if __name__ == "__main__":
    main()
