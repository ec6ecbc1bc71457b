"""Sweep throughput and the projected time of the whole paper programme on this machine.

    python benchmarks/bench_sweep.py [--per-stratum 8] [--weak 60] [--acrobot-per-stratum 1]
                                     [--workers 2]

1. Measures, per stratum and experiment kind, the cost of one network x grid point
   (20 episodes, baseline shared) through the sweep's own job function, on a sample of
   the published CartPole networks (../shared/golden, competent strata) and freshly
   sampled weak pool networks, on random-RNN controls of the sampled competent networks
   (the pool's own control generator: mostly weak, short episodes, so the control costs
   far less per point than its sources), and on golden Acrobot networks of each stratum
   (``--acrobot-per-stratum``), weighted by the published pool's stratum counts.
2. Projects the paper's programme (pool of 50,000 x 75 points, extended, non-stationary,
   OFF->ON, dose-response, Acrobot, random-RNN control, and the 270 GA runs: CartPole,
   Acrobot and non-stationary Acrobot, conditions A, B, C x 30, from one whole run of
   each, or ``--ga-generations``) with the published stratum counts, next to the
   published 7,700 core-hours, which include the GA runs (target: under 100 core-hours,
   issue 3; issue 14's: under 12).
3. Runs a real ``morphoplast sweep`` over pool samples of two sizes with two workers and
   prints the peak memory of each, which must not grow with the pool (rows stream to
   Parquet in parts; target under 2 GiB for the 50,000-network primary sweep).
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import subprocess
import sys
import tempfile
import time
from functools import partial
from pathlib import Path

import numpy as np
from morphoplast.development import grow_network, random_genome
from morphoplast.evo.algorithm import run_ga
from morphoplast.evo.fitness import individual_fitness
from morphoplast.evo.toolbox import make_toolbox
from morphoplast.runs.campaign import campaign_specs
from morphoplast.runs.cli import compose
from morphoplast.runs.pool import PoolSpec, control_chunk, genome_chunk
from morphoplast.runs.sweep import SweepSpec, network_rows, sweep_spec

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))
from golden import load_golden  # noqa: E402

# Each experiment's grid, seeds, variant, switch steps and protocol: its study config,
# exactly as ``morphoplast sweep study=<name>`` runs it.
KINDS = {
    "primary": "primary",
    "extended": "extended",
    "nonstationary": "nonstationary_heavy_pole",
    "off_on": "off_on_heavy_pole",
    "dose": "dose_response",
    "acrobot_static": "acrobot_static",
    "acrobot_ns": "acrobot_nonstationary",
    "acrobot_extended_static": "acrobot_extended_static",
    "acrobot_extended_ns": "acrobot_extended_nonstationary",
}
# the Acrobot grids: (static, non-stationary) kinds of each
ACROBOT_GRIDS = {
    "primary": ("acrobot_static", "acrobot_ns"),
    "extended": ("acrobot_extended_static", "acrobot_extended_ns"),
}
ACROBOT_KINDS = tuple(kind for kinds in ACROBOT_GRIDS.values() for kind in kinds)
# Published pool composition (paper, section 3.2 / Acrobot section 4.4)
CARTPOLE_STRATA = {
    "weak": 47_638,
    "low_mid": 1_235,
    "high_mid": 256,
    "near_perfect": 102,
    "perfect": 769,
}
# the published Acrobot pool's 513 non-weak networks by stratum (paper, Table 4)
ACROBOT_STRATA = {"low_mid": 71, "high_mid": 74, "near_perfect": 281, "perfect": 87}
ACROBOT_NONWEAK = sum(ACROBOT_STRATA.values())
CONTROL_PER_NETWORK = 5  # random digraphs per competent network (11,810 in all)
CONTROL_SEED = 0
PUBLISHED_CORE_HOURS = 7_700
# the GA campaigns (spec section 7): per task (campaign preset) conditions A, B, C x 30
# runs of 201 generations (the initial population and 200 bred ones)
GA_RUNS, GA_GENERATIONS = 30, 201
GA_TASKS = ("cartpole", "acrobot", "acrobot_ns")  # the campaign presets the paper ran


def pool_rows_of(records: list[dict]) -> list[dict]:
    return [
        {
            "network_id": r["network_id"],
            "source": "morphonas",
            "stratum": r["stratum"],
            "genome": json.dumps(r["genome"]),
            "edges": None,
            "n_neurons": r["n_neurons"],
        }
        for r in records
    ]


def control_rows(records: list[dict]) -> list[dict]:
    """The random-RNN control pool rows (``pool control.enabled=true``, one per network)
    of golden networks: random digraphs with their neuron and edge counts."""
    sources = [{**r, "baseline_seeds": r["pool_eval_seeds"]} for r in records]
    return control_chunk("cartpole", 1, CONTROL_SEED, sources)


def study(name: str) -> SweepSpec:
    return sweep_spec(compose("sweep", [f"study={name}"]))


def seconds_per_point(spec: SweepSpec, rows) -> float:
    network_rows(spec, rows[:1])  # compile / warm caches
    t0 = time.perf_counter()
    network_rows(spec, rows)
    points = len(rows) * len(spec.points()) * len(spec.switch_steps)
    return (time.perf_counter() - t0) / points


def ga_seconds_per_run(task: str, condition: str, generations: int) -> float:
    """CPU seconds of one full GA run of ``morphoplast campaign campaign=<task>`` (seed
    1000, one process, the campaign's own settings, fitness function and cache, development
    included): measured when ``generations`` is 201, else
    projected from its first ``generations`` generations, a rough figure (later
    generations hold more competent networks: longer CartPole episodes, shorter Acrobot
    ones; 20 generations overstated an Acrobot run by about 2x)."""
    overrides = [f"campaign={task}", f"conditions=[{condition}]", "seeds=[1000]"]
    (spec,) = campaign_specs(compose("campaign", [*overrides, f"ga.generations={generations - 1}"]))
    toolbox = make_toolbox(spec.condition, spec.shape, spec.operators)
    fitness = partial(individual_fitness, spec.task)
    with tempfile.TemporaryDirectory() as tmp:
        t0 = time.process_time()
        run_ga(toolbox, spec.ga, spec.seed, lambda inds: [fitness(i) for i in inds],
               Path(tmp) / "run.json")  # fmt: skip
        seconds = time.process_time() - t0
    return seconds * GA_GENERATIONS / generations


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--per-stratum", type=int, default=8)
    parser.add_argument("--weak", type=int, default=60)
    parser.add_argument("--acrobot-per-stratum", type=int, default=1)
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--memory-networks", type=int, nargs=2, default=(200, 800))
    parser.add_argument(
        "--ga-generations", type=int, default=GA_GENERATIONS,
        help="generations of each GA condition timed (201: whole runs; fewer: projected)",
    )  # fmt: skip
    args = parser.parse_args()
    rng = np.random.default_rng(0)
    cartpole = [r for r in load_golden("cartpole_networks") if r["stratum"] != "weak"]
    by_stratum, controls = {}, {}
    for s in ("low_mid", "high_mid", "near_perfect", "perfect"):
        group = [r for r in cartpole if r["stratum"] == s]
        take = rng.choice(len(group), size=min(args.per_stratum, len(group)), replace=False)
        sample = [group[i] for i in sorted(take)]
        by_stratum[s], controls[s] = pool_rows_of(sample), control_rows(sample)
    weak_rows = [
        r
        for r in genome_chunk(
            PoolSpec("cartpole", 3_000_000, 4 * args.weak, 10, 10), 0, 4 * args.weak
        )
        if r["stratum"] == "weak"
    ]
    by_stratum["weak"] = weak_rows[: args.weak]
    print(f"machine: {os.cpu_count()} cores; per-core figures from one process")

    # 1. cost per network x point, by stratum and kind
    specs = {kind: study(name) for kind, name in KINDS.items()}

    def size(kind: str) -> int:  # network x point evaluations per network
        return len(specs[kind].points()) * len(specs[kind].switch_steps)

    cost = {}
    for kind in ("primary", "extended", "nonstationary", "off_on", "dose"):
        for s, rows in by_stratum.items():
            if s == "weak" and kind not in ("primary", "extended"):
                continue  # the other experiments exclude weak networks
            cost[kind, s] = seconds_per_point(specs[kind], rows)
    # the control's networks are mostly weak (short episodes) whatever their source
    for s, rows in controls.items():
        cost["control", s] = seconds_per_point(specs["primary"], rows)
    primary_rate = {s: 1 / cost["primary", s] for s in by_stratum}
    print("\nprimary sweep, evaluations (network x point x 20 episodes) per second per core:")
    for s, rate in primary_rate.items():
        print(f"  {s:<13} {rate:9.1f} /s  ({1000 / rate:.2f} ms each)")
    pool_mix = sum(CARTPOLE_STRATA[s] * cost["primary", s] for s in CARTPOLE_STRATA)
    pool_rate = sum(CARTPOLE_STRATA.values()) / pool_mix
    print(
        f"  published pool mix: {pool_rate:.1f} evaluations/s/core, "
        f"{args.workers * pool_rate:.1f}/s on {args.workers} cores"
    )
    control_mix = sum(CARTPOLE_STRATA[s] * cost["control", s] for s in controls)
    control_rate = sum(CARTPOLE_STRATA[s] for s in controls) / control_mix
    print(f"  random-RNN control (published source mix): {control_rate:.1f} evaluations/s/core")

    # Acrobot: golden networks of each stratum (weak ones and strong ones end their
    # episodes at different times), weighted by the published counts; each grid timed on
    # its own: the extended grid's micro-eta points end their episodes sooner (0.4-0.8x
    # the 22-point grid's cost per point, by network)
    acrobot = [r for r in load_golden("acrobot_networks") if r["stratum"] != "weak"]
    acro_cost = {}
    for s in ACROBOT_STRATA:
        rows = pool_rows_of([r for r in acrobot if r["stratum"] == s][: args.acrobot_per_stratum])
        for kind in ACROBOT_KINDS:
            acro_cost[kind, s] = seconds_per_point(specs[kind], rows)

    def acro_mix(kind: str) -> float:  # seconds per point, averaged over the 513
        return sum(n * acro_cost[kind, s] for s, n in ACROBOT_STRATA.items()) / ACROBOT_NONWEAK

    for grid, (static, ns) in ACROBOT_GRIDS.items():
        print(
            f"  acrobot {grid} ({size(static)} points, published mix): "
            f"{1 / acro_mix(static):.1f} evaluations/s/core static, "
            f"{1 / acro_mix(ns):.1f} non-stationary"
        )

    # pool generation: seconds per sampled seed (develop + validity + baseline if valid)
    t0 = time.perf_counter()
    n_pool = 400
    genome_chunk(PoolSpec("cartpole", 3_100_000, n_pool, 10, 10), 0, n_pool)
    pool_seed_cost = (time.perf_counter() - t0) / n_pool
    t0 = time.perf_counter()
    for i in range(40):
        grow_network(random_genome(5_000_000 + i, 20, 20), 6, 3)
    acro_seed_cost = (time.perf_counter() - t0) / 40

    ga_cost = {
        (task, c): ga_seconds_per_run(task, c, args.ga_generations)
        for task in GA_TASKS
        for c in "ABC"
    }
    timed = (
        "whole runs"
        if args.ga_generations >= GA_GENERATIONS
        else f"projected from their first {args.ga_generations} generations"
    )
    print(f"\nGA runs (seed 1000, one core), {timed}:")
    for (task, c), seconds in ga_cost.items():
        print(f"  {task:<9} condition {c}: {seconds:7.0f} s per run of 201 generations")

    # 2. the programme
    nonweak = {s: n for s, n in CARTPOLE_STRATA.items() if s != "weak"}
    n_nonweak = sum(nonweak.values())

    def mix(kind: str, counts: dict[str, int]) -> float:
        return sum(n * cost[kind, s] for s, n in counts.items())

    seeds_needed = 50_000 / 0.27  # about 27% of sampled genomes are valid
    programme = {
        "pool 50,000 (185k genomes sampled)": seeds_needed * pool_seed_cost,
        f"primary 50,000 x {size('primary')}": size("primary") * mix("primary", CARTPOLE_STRATA),
        f"extended 2,862 x {size('extended')}": size("extended")
        * (mix("extended", nonweak) + 500 * cost["extended", "weak"]),
        f"non-stationary 2 variants x 2,362 x {size('nonstationary')}": 2
        * size("nonstationary")
        * mix("nonstationary", nonweak),
        f"OFF->ON 2 variants x 2,362 x {size('off_on')}": 2
        * size("off_on")
        * mix("off_on", nonweak),
        f"dose-response 2,362 x {size('dose')}": size("dose") * mix("dose", nonweak),
        "Acrobot pool 5,000 genomes": 5_000 * acro_seed_cost,
        f"Acrobot {ACROBOT_NONWEAK} x ({size('acrobot_static')} + "
        f"{size('acrobot_extended_static')}) static + non-stationary": ACROBOT_NONWEAK
        * sum(size(kind) * acro_mix(kind) for kind in ACROBOT_KINDS),
        f"random-RNN control {CONTROL_PER_NETWORK * n_nonweak:,} x {size('primary')}": size(
            "primary"
        )
        * CONTROL_PER_NETWORK
        * mix("control", nonweak),
    }
    for task in GA_TASKS:
        programme[f"GA {task}: A, B, C x {GA_RUNS} runs x {GA_GENERATIONS} generations"] = (
            GA_RUNS * sum(ga_cost[task, c] for c in "ABC")
        )
    total = sum(programme.values())
    print("\nprojected programme on this machine (core-hours):")
    for name, seconds in programme.items():
        print(f"  {name:<52} {seconds / 3600:8.2f}")
    print(
        f"  {'total':<52} {total / 3600:8.2f}  (published {PUBLISHED_CORE_HOURS:,}: "
        f"{PUBLISHED_CORE_HOURS * 3600 / total:.0f}x; targets < 100 and, issue 14's, < 12: "
        f"{'OK' if total / 3600 < 12 else 'ABOVE TARGET'})"
    )
    print(
        f"  wall time on {args.workers} cores: {total / 3600 / args.workers:.1f} h; "
        f"non-weak networks counted: {n_nonweak}"
    )

    # 3. peak memory of real sweeps of two pool sizes
    print("\npeak memory of `morphoplast sweep study=primary` (2 workers):")
    with tempfile.TemporaryDirectory() as tmp:
        for n in args.memory_networks:
            pool = Path(tmp) / f"pool{n}"
            subprocess.run(
                [
                    sys.executable,
                    "-m",
                    "morphoplast.runs.cli",
                    "pool",
                    f"n_seeds={int(n / 0.27)}",
                    f"out={pool}",
                    "executor=serial",
                ],
                check=True,
                capture_output=True,
            )
            code = (
                "import resource, sys; from morphoplast.runs.cli import main; "
                f"rc = main(['sweep', 'study=primary', 'pool={pool}', "
                f"'out={Path(tmp) / f'sweep{n}'}', 'analyze=false', "
                f"'executor.workers={args.workers}']); "
                "print(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss, "
                "resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss)"
            )
            t0 = time.perf_counter()
            out = subprocess.run(
                [sys.executable, "-c", code], check=True, capture_output=True, text=True
            ).stdout.split()
            seconds = time.perf_counter() - t0
            parent, child = int(out[-2]) / 1024, int(out[-1]) / 1024
            print(
                f"  {n:>6} networks x 75 points: {seconds:6.1f} s; peak RSS main "
                f"{parent:.0f} MiB, largest worker {child:.0f} MiB"
            )
    print(
        f"this process: peak RSS "
        f"{resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024:.0f} MiB"
    )


if __name__ == "__main__":
    main()
