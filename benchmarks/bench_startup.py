"""Start-up of a command (issue 14's target: ``develop`` and ``evaluate`` <= 0.5 s).

    python benchmarks/bench_startup.py [--runs 5]

Wall time of fresh processes, best of ``--runs`` (the numba cache warm): the interpreter
alone, the imports under every command, the floor numba sets for any process that runs
a compiled kernel (import, then its first cached kernel: numba builds its typing and
lowering registries on that first call), and the two commands end to end on one valid
published CartPole pool genome (``evaluate`` with one seed), as a user runs them: on
numba's JIT, and with their kernels built ahead of time (``morphoplast compile``, run
here first; a command without a build for its kernels runs on the JIT).

The processes run with Python's default of caching modules' bytecode: a
``PYTHONDONTWRITEBYTECODE`` in the environment (this sandbox sets it) is left out, since
compiling the package's own sources again in every process costs some 0.07 s.
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from bench_development import valid_pool_genomes
from morphoplast.aot_build import WARM_UPS

TARGET_SECONDS = 0.5

STAGES = {
    "interpreter (python -c pass)": "pass",
    "numpy": "import numpy",
    "omegaconf + hydra (every command's config)": "import omegaconf, hydra.compose",
    "numba": "import numba",
    "numba and its first cached kernel (the floor of a compiled command)": (
        "import morphoplast; from morphoplast.development import develop, random_genome; "
        "develop(random_genome(7, 10, 10))"
    ),
}


def stage_argv(code: str) -> list[str]:
    """``code`` with the collector off, frozen at the end: as the commands run (cli.entry)."""
    return ["-c", f"import gc; gc.disable(); {code}; gc.freeze()"]


def best_seconds(argv: list[str], runs: int, aot: bool = False) -> float:
    env = os.environ | {"MORPHOPLAST_AOT": "1" if aot else "0"}
    env.pop("PYTHONDONTWRITEBYTECODE", None)
    best = float("inf")
    for _ in range(runs):
        start = time.perf_counter()
        subprocess.run([sys.executable, *argv], check=True, capture_output=True, env=env)
        best = min(best, time.perf_counter() - start)
    return best


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--runs", type=int, default=5)
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        genome = Path(tmp, "genome.jsonl")
        genome.write_text(valid_pool_genomes(1)[0] + "\n")
        command = ["-m", "morphoplast.runs.cli"]
        commands = {
            "morphoplast develop, 1 genome": [*command, "develop", f"input={genome}",
                                              f"out={Path(tmp, 'net.jsonl')}"],
            "morphoplast evaluate, 1 genome x 1 seed": [*command, "evaluate", f"input={genome}",
                                                        f"out={Path(tmp, 'ev.jsonl')}",
                                                        "seeds=[42]"],
        }  # fmt: skip
        for argv in commands.values():  # fill the numba cache outside the timing
            subprocess.run([sys.executable, *argv], check=True, capture_output=True)
        built = ",".join(WARM_UPS)  # every command that has an ahead-of-time build
        subprocess.run([sys.executable, *command, "compile", f"commands=[{built}]"],
                       check=True, capture_output=True)  # fmt: skip
        print(f"start-up, best of {args.runs} fresh processes (wall time; bytecode cached):")
        for label, code in STAGES.items():
            print(f"  {label}: {best_seconds(stage_argv(code), args.runs):.2f} s")
        for label, argv in commands.items():
            for aot, how in ((False, "numba's JIT"), (True, "built ahead of time")):
                seconds = best_seconds(argv, args.runs, aot)
                print(f"  {label}, {how}: {seconds:.2f} s (target {TARGET_SECONDS} s: "
                      f"{seconds / TARGET_SECONDS:.1f}x it)")  # fmt: skip


if __name__ == "__main__":
    main()
