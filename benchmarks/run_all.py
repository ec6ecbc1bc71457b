"""Run every benchmark in turn: ``python benchmarks/run_all.py [--quick] [--reference PATH]``.

--quick shortens the campaign benchmark to 20 generations, the sweep samples (and its GA
runs to 10 generations) and the development samples. --reference PATH (the published
repository's ``code`` directory, with torch installed) adds ``bench_reference.py``: the
published sweep job timed beside the project.
"""

import argparse
import subprocess
import sys
from pathlib import Path

HERE = Path(__file__).resolve().parent
QUICK = {
    "bench_development.py": ["--genomes", "100", "--command-genomes", "600"],
    "bench_campaign.py": ["--runs", "1", "--generations", "20", "--ties", "reference"],
    "bench_sweep.py": (
        "--per-stratum 3 --weak 20 --memory-networks 60 240 --ga-generations 10".split()
    ),
}
BENCHMARKS = (
    "bench_development.py",
    "bench_startup.py",
    "bench_envs.py",
    "bench_controller.py",
    "bench_evaluator.py",
    "bench_fast.py",
    "bench_campaign.py",
    "bench_sweep.py",
    "bench_tasks.py",
    "bench_encodings.py",
    "bench_rules.py",
)


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true")
    parser.add_argument("--reference", type=Path)
    args = parser.parse_args()
    benchmarks = {name: QUICK.get(name, []) if args.quick else [] for name in BENCHMARKS}
    if args.reference is not None:
        benchmarks["bench_reference.py"] = ["--reference", str(args.reference)]
    failed = []
    for name, extra in benchmarks.items():
        print(f"\n===== {name} =====", flush=True)
        if subprocess.run([sys.executable, str(HERE / name), *extra]).returncode:
            failed.append(name)
    if failed:
        print(f"\nfailed: {', '.join(failed)}")
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
