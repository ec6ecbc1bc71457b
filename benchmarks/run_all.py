"""Run every benchmark in turn: ``python benchmarks/run_all.py [--quick]``.

--quick shortens the campaign benchmark to 20 generations, the sweep samples (and its GA
runs to 10 generations) and the development samples.
"""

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


def main() -> int:
    quick = "--quick" in sys.argv[1:]
    failed = []
    for name in (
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
    ):
        print(f"\n===== {name} =====", flush=True)
        args = QUICK.get(name, []) if quick else []
        if subprocess.run([sys.executable, str(HERE / name), *args]).returncode:
            failed.append(name)
    if failed:
        print(f"\nfailed: {', '.join(failed)}")
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
