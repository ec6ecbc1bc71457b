"""Development throughput: the engine per core, and ``morphoplast develop`` end to end.

    python benchmarks/bench_development.py [--genomes 300] [--command-genomes 2000]

1. One core: the compiled engine in this process (genome -> network with diameter and
   I/O, i.e. everything ``morphoplast develop`` does per line except JSON), on the 10x10
   and 20x20 pools. The published code develops about 5 genomes/s per core on 10x10 / 200
   steps; targets: >= 50/s (10x10) and >= 10/s (20x20). The plain NumPy reference is timed
   on a few genomes for the ratio.
2. The command (issue 14): ``morphoplast develop`` in a fresh process on the first valid
   genomes of the published CartPole pool (>= 6 neurons and >= 5 edges, as the pool keeps
   them), JSONL in and out, on 1 line and on ``--command-genomes`` lines, best of 3 runs
   each: the start-up (the 1-line run) and the marginal time per genome (the difference
   over the extra lines), against the reference's 265 ms per genome through its own code
   (issue 14's measurement; the published code is not in this sandbox). Target: >= 200x.
   The start-up varies by a few tenths of a second from run to run, which the marginal
   time inherits divided by the line count: 2,000 lines keep that under about 0.15 ms.
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from morphoplast.development import develop, grow_network, random_genome
from morphoplast.development.reference import develop_reference
from morphoplast.runs.pool import PUBLISHED

POOLS = {
    # name: (start seed of the published pool, grid, task dims, target/s, published/s)
    "cartpole 10x10": (3_000_000, 10, (4, 2), 50.0, 5.0),
    "acrobot 20x20": (5_000_000, 20, (6, 3), 10.0, None),
}
REFERENCE_MS_PER_GENOME = 265.0  # the published code through its own entry point (issue 14)


def throughput(genomes, dims) -> float:
    start = time.perf_counter()
    for g in genomes:
        grow_network(g, *dims)
    return len(genomes) / (time.perf_counter() - start)


def valid_pool_genomes(count: int) -> list[str]:
    """JSON of the first ``count`` genomes of the published CartPole pool whose networks
    the pool keeps (>= 6 neurons, >= 5 edges)."""
    pool = PUBLISHED["cartpole"]
    lines, seed = [], pool["start_seed"]
    while len(lines) < count:
        genome = random_genome(seed, pool["size"], pool["size"])
        net = grow_network(genome, 4, 2)
        if net.n_neurons >= pool["min_neurons"] and net.n_edges >= 5:
            lines.append(genome.to_json())
        seed += 1
    return lines


def command_seconds(path: Path, out: Path, runs: int = 3) -> float:
    """Best wall time of ``morphoplast develop`` on ``path`` in a fresh process."""
    argv = [sys.executable, "-m", "morphoplast.runs.cli", "develop", f"input={path}",
            f"out={out}", "task=cartpole"]  # fmt: skip
    best = float("inf")
    for _ in range(runs):
        start = time.perf_counter()
        subprocess.run(argv, check=True, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        best = min(best, time.perf_counter() - start)
    return best


def command_times(count: int) -> tuple[float, float]:
    """(start-up s, marginal ms per genome) of ``morphoplast develop`` on ``count`` lines."""
    lines = valid_pool_genomes(count)
    with tempfile.TemporaryDirectory() as tmp:
        one, many = Path(tmp, "one.jsonl"), Path(tmp, "many.jsonl")
        one.write_text(lines[0] + "\n")
        many.write_text("\n".join(lines) + "\n")
        command_seconds(one, Path(tmp, "out.jsonl"), runs=1)  # numba cache warm
        start_up = command_seconds(one, Path(tmp, "out.jsonl"))
        total = command_seconds(many, Path(tmp, "out.jsonl"))
    return start_up, (total - start_up) / (count - 1) * 1e3


def command_figures(count: int) -> None:
    start_up, marginal_ms = command_times(count)
    ratio = REFERENCE_MS_PER_GENOME / marginal_ms
    verdict = "OK" if ratio >= 200 else "BELOW TARGET"
    print(f"morphoplast develop, {count} valid CartPole pool genomes: start-up {start_up:.2f} s "
          f"(target 0.5 s), {marginal_ms:.2f} ms per genome marginal; reference "
          f"{REFERENCE_MS_PER_GENOME:.0f} ms -> {ratio:.0f}x (target 200x: {verdict})")  # fmt: skip


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--genomes", type=int, default=300)
    parser.add_argument("--command-genomes", type=int, default=2000)
    args = parser.parse_args()
    print(f"machine: {os.cpu_count()} cores; figures are per core (one process)")
    for name, (start, size, dims, target, published) in POOLS.items():
        genomes = [random_genome(start + i, size, size) for i in range(args.genomes)]
        develop(genomes[0])  # compile / load the numba cache outside the timing
        rate = throughput(genomes, dims)
        few = genomes[:5]
        t0 = time.perf_counter()
        for g in few:
            develop_reference(g)
        plain = len(few) / (time.perf_counter() - t0)
        verdict = "OK" if rate >= target else "BELOW TARGET"
        versus = f"published ~{published:.0f}/s -> {rate / published:.0f}x" if published else ""
        print(
            f"{name}: {rate:8.1f} genomes/s/core (target {target:.0f}: {verdict}); "
            f"plain NumPy reference {plain:.1f}/s -> {rate / plain:.0f}x; {versus}"
        )
    command_figures(args.command_genomes)


if __name__ == "__main__":
    main()
