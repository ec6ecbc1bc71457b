"""Start-up: numba's BLAS check without ``scipy.linalg``'s package, and the command's
garbage-collector handling (``_startup``, ``runs.cli.entry``)."""

from __future__ import annotations

import gc
import json
import os
import subprocess
import sys
import textwrap

from morphoplast.runs.cli import main


def run_python(code: str) -> dict:
    env = os.environ | {"MORPHOPLAST_AOT": "0"}  # the JIT's start-up, whatever is built
    done = subprocess.run(
        [sys.executable, "-c", textwrap.dedent(code)], capture_output=True, text=True, env=env
    )
    assert done.returncode == 0, done.stderr
    return json.loads(done.stdout.strip().splitlines()[-1])


def test_numba_finds_blas_without_importing_scipy_linalg():
    seen = run_python("""
        import json, sys
        import numpy as np
        import morphoplast
        from morphoplast.development import Genome, develop
        from morphoplast.development.genome import random_genome
        develop(random_genome(7, 10, 10))  # numba loads a kernel: its registries
        import numba.np.arraymath as arraymath
        before = {
            "have_blas": arraymath._HAVE_BLAS,
            "linalg_modules": sorted(m for m in sys.modules if m.startswith("scipy.linalg")),
            "finders": [type(f).__name__ for f in sys.meta_path],
        }
        import numba
        import scipy.linalg, scipy.stats  # the ordinary package, importable as ever

        @numba.njit
        def blas_calls(a, b):
            return np.dot(a, b), np.convolve(a, b)

        a, b = np.linspace(0.1, 1.3, 7), np.linspace(-2.0, 0.5, 7)
        dot, conv = blas_calls(a, b)
        print(json.dumps(before | {
            "dot": [dot, float(np.dot(a, b))],
            "convolve": bool(np.allclose(conv, np.convolve(a, b))),
            "cython_blas": hasattr(scipy.linalg, "cython_blas"),
            "solve": scipy.linalg.solve(np.eye(2) * 2, np.ones(2)).tolist(),
            "mannwhitneyu": float(scipy.stats.mannwhitneyu([1, 2, 3], [4, 5, 6]).pvalue),
        }))
    """)
    assert seen["have_blas"] is True  # numba's np.dot and np.convolve as without us
    assert seen["linalg_modules"] == []  # the stand-in and the extension taken out again
    assert "_NumbaArraymathFinder" not in seen["finders"]  # it removed itself
    assert seen["dot"][0] == seen["dot"][1] and seen["convolve"]
    assert seen["cython_blas"] and seen["solve"] == [0.5, 0.5]
    assert seen["mannwhitneyu"] == 0.1


def test_scipy_linalg_imported_first_is_left_alone():
    seen = run_python("""
        import json, sys
        import scipy.linalg
        real = sys.modules["scipy.linalg"]
        import morphoplast
        from morphoplast.development import develop
        from morphoplast.development.genome import random_genome
        develop(random_genome(7, 10, 10))
        import numba.np.arraymath as arraymath
        print(json.dumps({
            "same": sys.modules["scipy.linalg"] is real,
            "have_blas": arraymath._HAVE_BLAS,
            "finders": [type(f).__name__ for f in sys.meta_path],
        }))
    """)
    assert seen == {"same": True, "have_blas": True, "finders": seen["finders"]}
    assert "_NumbaArraymathFinder" not in seen["finders"]


def test_main_in_process_leaves_the_collector_as_it_was(tmp_path, capsys):
    # only the console entry (`entry`) turns the collector off and freezes objects; a
    # caller of `main` (tests, notebooks) keeps its collector untouched
    frozen = gc.get_freeze_count()
    assert main(["develop", f"input={tmp_path / 'missing.jsonl'}", f"out={tmp_path / 'o'}"]) == 2
    assert gc.isenabled() and gc.get_freeze_count() == frozen
    assert "missing.jsonl" in capsys.readouterr().err


def test_the_console_entry_keeps_exit_codes_and_output(tmp_path):
    genome = tmp_path / "g.jsonl"
    code = "from morphoplast.development.genome import random_genome; "
    code += f"open({str(genome)!r}, 'w').write(random_genome(3, 10, 10).to_json() + '\\n')"
    subprocess.run([sys.executable, "-c", code], check=True)
    out = tmp_path / "net.jsonl"
    ok = subprocess.run(
        [sys.executable, "-m", "morphoplast.runs.cli", "develop", f"input={genome}", f"out={out}"],
        capture_output=True,
        text=True,
    )
    assert ok.returncode == 0, ok.stderr
    in_process = tmp_path / "net_in_process.jsonl"
    assert main(["develop", f"input={genome}", f"out={in_process}"]) == 0
    assert out.read_text() == in_process.read_text()
    assert json.loads(out.read_text())["n_neurons"] > 0
    bad = subprocess.run(
        [sys.executable, "-m", "morphoplast.runs.cli", "develop", "input=x", "out=y", "nope=1"],
        capture_output=True,
        text=True,
    )
    assert bad.returncode == 2 and "nope" in bad.stderr


def test_the_console_entry_ends_quietly_when_its_reader_is_gone():
    read_end, write_end = os.pipe()
    os.close(read_end)  # every write to the pipe now fails (EPIPE)
    try:
        done = subprocess.run(
            [sys.executable, "-m", "morphoplast.runs.cli", "--help"],
            stdout=write_end,
            stderr=subprocess.PIPE,
            text=True,
        )
    finally:
        os.close(write_end)
    assert done.returncode == 1
    assert "Traceback" not in done.stderr and "BrokenPipeError" not in done.stderr
