"""Development throughput: genomes per second per core on the 10x10 and 20x20 pools.

    python benchmarks/bench_development.py [--genomes 300]

One core: the compiled engine in this process (genome -> network with diameter and I/O,
i.e. everything ``morphoplast develop`` does per line except JSON). The published code
develops about 5 genomes/s per core on 10x10 / 200 steps; targets: >= 50/s (10x10) and
>= 10/s (20x20). The plain NumPy reference is timed on a few genomes for the ratio.
"""

from __future__ import annotations

import argparse
import os
import time

from morphoplast.development import develop, grow_network, random_genome
from morphoplast.development.reference import develop_reference

POOLS = {
    # name: (start seed of the published pool, grid, task dims, target/s, published/s)
    "cartpole 10x10": (3_000_000, 10, (4, 2), 50.0, 5.0),
    "acrobot 20x20": (5_000_000, 20, (6, 3), 10.0, None),
}


def throughput(genomes, dims) -> float:
    start = time.perf_counter()
    for g in genomes:
        grow_network(g, *dims)
    return len(genomes) / (time.perf_counter() - start)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--genomes", type=int, default=300)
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


if __name__ == "__main__":
    main()
