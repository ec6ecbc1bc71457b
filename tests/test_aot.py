"""Kernels built ahead of time (``morphoplast._jit``, ``morphoplast.aot_build``): the same
bits as numba's JIT, used only for the argument types they were built for, and commands
that run them without importing numba."""

from __future__ import annotations

import json
import os
import pickle
import shutil
import subprocess
import sys
import sysconfig
import textwrap
from typing import NamedTuple

import numba
import numpy as np
import pytest
from golden import load_golden
from morphoplast import _jit, aot_build
from morphoplast._jit import argument_key, njit
from morphoplast._kernel_cache import PREFIX, kernel_digest
from morphoplast.development import Genome, grow_network
from morphoplast.development import grow as G
from morphoplast.development.network import Network
from morphoplast.envs.twins import AcrobotTag, CartPoleTag
from morphoplast.evaluation.evaluator import Episodes, Points, evaluate
from morphoplast.plasticity.rules import OFF_ON
from test_development import assert_network_matches


class Pair(NamedTuple):
    a: object
    b: object


@njit(error_model="numpy")
def ratio(a, b):
    """Divides as NumPy does (inf at zero); pycc's own default would raise."""
    return a / b


def warm_up_ratio():
    ratio(1.0, 2.0)


@pytest.fixture(scope="module")
def build(tmp_path_factory):
    """One build of ``develop``, ``evaluate`` and ``ratio``, where a command whose numba
    cache base is ``base`` looks for it; its table loaded here while the tests run."""
    compiler = (sysconfig.get_config_var("CC") or "cc").split()[0]
    if shutil.which(compiler) is None:  # the build is optional; the JIT runs everything
        pytest.skip(f"no C compiler ({compiler}): morphoplast compile cannot build here")
    base = tmp_path_factory.mktemp("cache-base")
    directory = base / f"{PREFIX}{kernel_digest()}" / f"aot-{_jit.cpu_key()}"
    aot_build.WARM_UPS["ratio (test)"] = warm_up_ratio
    try:
        aot_build.build(["develop", "evaluate", "ratio (test)"], directory)
    finally:
        del aot_build.WARM_UPS["ratio (test)"]
    calls = {}

    def counted(name, compiled):
        def call(*args):
            calls[name] = calls.get(name, 0) + 1
            return compiled(*args)

        return call

    table = {
        qualname: {key: counted(qualname, f) for key, f in entries.items()}
        for qualname, entries in _jit.load_build(directory).items()
    }
    use_table(table)
    yield base, directory, calls
    _jit.forget_build()


SAMPLES = [
    1,
    -(2**62),
    2.5,
    True,
    np.float64(1.0),
    np.float32(1.0),
    np.int64(3),
    np.int32(3),
    np.uint8(3),
    np.bool_(True),
    *(np.zeros(6, dtype=d) for d in (np.float64, np.float32, np.int64, np.int32, np.bool_)),
    np.zeros((2, 3)),
    np.zeros((2, 3), order="F"),
    np.zeros((3, 4))[:, ::2],  # neither C nor F
    np.zeros((2, 3, 4)),
    np.zeros(1),  # 1 element: C and F at once
    np.zeros((1, 5)),
    np.frombuffer(bytes(17), dtype=np.float64, count=2, offset=1),  # unaligned, read-only
    None,
    (),
    (1, 2),
    (1, 2.0),
    (np.zeros(2), 1),
    CartPoleTag(),  # the tasks' codes: empty named tuples, one numba type per task
    AcrobotTag(),
    Pair(1, 2),
    Pair(1.0, 2),
]


def test_equal_argument_keys_mean_equal_numba_types():
    ro = np.zeros(6)
    ro.flags.writeable = False
    samples = [*SAMPLES, ro]
    keys = [argument_key((x,)) for x in samples]
    assert None not in keys
    for x, kx in zip(samples, keys, strict=True):
        for y, ky in zip(samples, keys, strict=True):
            if kx == ky:
                assert numba.typeof(x) == numba.typeof(y), (kx, x, y)
    assert argument_key((2**63,)) is None and argument_key(("text",)) is None
    assert argument_key(([1],)) is None and argument_key(((1, "a"),)) is None


def test_a_build_develops_the_golden_networks_bit_for_bit(build):
    _, _, calls = build
    before = dict(calls)
    for name, dims in (("cartpole_networks", (4, 2)), ("acrobot_networks", (6, 3))):
        for record in load_golden(name)[:40]:
            net = grow_network(Genome.from_dict(record["genome"]), *dims)
            assert_network_matches(record, net)
    used = {k: calls.get(k, 0) - before.get(k, 0) for k in calls}
    assert used["morphoplast.development.grow.advance"] == 80
    assert used["morphoplast.development.grow.final_arrays"] == 80
    assert used["morphoplast.development.network._controller_arrays"] == 80


def test_a_build_evaluates_the_golden_networks_to_the_references_rewards(build):
    _, _, calls = build
    before = calls.get("morphoplast.evaluation.rollout.rollout_points", 0)
    n = 0
    for name, task, dims in (
        ("cartpole_networks", "cartpole", (4, 2)),
        ("acrobot_networks", "acrobot", (6, 3)),
    ):
        for r in [r for r in load_golden(name) if r.get("pool_rewards")][:20]:
            net = Network.from_record(r, *dims)
            ev = evaluate(net, Episodes(task, seeds=r["pool_eval_seeds"]), Points.one())
            assert ev.rewards[0].tolist() == r["pool_rewards"], r["network_id"]
            n += 1
    assert calls["morphoplast.evaluation.rollout.rollout_points"] - before == n == 40


def use_table(table: dict) -> None:
    """Kernels look their builds up in ``table`` from their next call."""
    _jit.forget_build()
    _jit._aot_table = table


def test_a_build_evaluates_plastic_points_as_the_jit_does(build):
    _, _, calls = build
    points = Points([0.0, 0.05, -0.02, 0.1], [0.0, 0.01, 0.05, 0.0], [0, 0, OFF_ON, 0])
    runs = {}
    table = _jit._aot_table
    for aot in (True, False):
        use_table(table if aot else {})  # {}: no build, the JIT
        before = calls.get("morphoplast.evaluation.rollout.rollout_points", 0)
        for r in load_golden("cartpole_plastic")[:4]:
            net = grow_network(Genome.from_dict(r["genome"]), 4, 2)
            for variant in (None, "heavy_pole"):
                episodes = Episodes("cartpole", seeds=range(42, 46), variant=variant)
                ev = evaluate(net, episodes, points)
                runs.setdefault(aot, []).append((ev.rewards.tolist(), ev.mean_abs_dw.tolist()))
        used = calls.get("morphoplast.evaluation.rollout.rollout_points", 0) - before
        assert used == (8 if aot else 0)
    use_table(table)
    assert runs[True] == runs[False]


def test_other_argument_types_run_on_the_jit(build):
    _, _, calls = build
    source = np.array([3, 1, 3, 2, 1], dtype=np.int32)  # built for int64
    target = np.array([0, 2, 0, 1, 2], dtype=np.int32)
    before = calls.get("morphoplast.development.grow.last_event_of_each_pair", 0)
    got = G.last_event_of_each_pair(source, target, 4)
    assert got.tolist() == G.last_event_of_each_pair_numpy(source, target, 4).tolist()
    assert calls.get("morphoplast.development.grow.last_event_of_each_pair", 0) == before
    assert G.last_event_of_each_pair.signatures  # the JIT compiled it for int32


def test_a_built_kernel_keeps_its_own_options(build):
    _, _, calls = build
    assert ratio(1.0, 0.0) == np.inf  # error_model="numpy", not pycc's default
    assert calls[f"{__name__}.ratio"] == 1


def test_kernels_pickle_by_name():
    assert pickle.loads(pickle.dumps(G.advance)) is G.advance


@pytest.mark.parametrize(
    "command", [["develop"], ["evaluate", "seeds=[42,43]", "eta=[0.0,0.05]", "decay=[0.01]"]]
)
def test_a_command_with_a_build_runs_without_numba(build, tmp_path, command):
    base, _, _ = build
    genome = load_golden("cartpole_networks")[0]["genome"]
    (tmp_path / "g.jsonl").write_text(json.dumps(genome) + "\n")
    code = textwrap.dedent("""
        import json, sys
        from morphoplast.runs.cli import main
        argv = sys.argv[3:] + ["input=" + sys.argv[1], "out=" + sys.argv[2]]
        status = main(argv)
        print(json.dumps({"status": status, "numba": "numba" in sys.modules}))
    """)
    seen = {}
    for aot in ("1", "0"):
        env = os.environ | {"MORPHOPLAST_AOT": aot}
        if aot == "1":  # where the build is (the JIT run keeps the warm numba cache)
            env |= {"MORPHOPLAST_NUMBA_CACHE_BASE": str(base)}
            env.pop("NUMBA_CACHE_DIR", None)
        out = tmp_path / f"out-{aot}.jsonl"
        done = subprocess.run(
            [sys.executable, "-c", code, str(tmp_path / "g.jsonl"), str(out), *command],
            capture_output=True,
            text=True,
            env=env,
        )
        assert done.returncode == 0, done.stderr
        seen[aot] = json.loads(done.stdout.strip().splitlines()[-1]) | {"out": out.read_text()}
    assert seen["1"]["status"] == seen["0"]["status"] == 0
    assert seen["1"]["numba"] is False and seen["0"]["numba"] is True
    assert seen["1"]["out"] == seen["0"]["out"]


def test_the_kernel_modules_import_without_numba():
    modules = [
        "morphoplast.evaluation.evaluator",
        "morphoplast.evaluation.rollout_rules",
        "morphoplast.evaluation.controller",
        "morphoplast.plasticity.rules",
        "morphoplast.envs.twins",
        "morphoplast.envs.twin_pendulum",
        "morphoplast.envs.twin_mountaincar",
        "morphoplast.envs.twin_mountaincar_continuous",
        "morphoplast.development",
    ]
    code = f"import importlib, sys; [importlib.import_module(m) for m in {modules!r}]; "
    code += "print('numba' in sys.modules, 'llvmlite.binding' in sys.modules)"
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert done.returncode == 0, done.stderr
    assert done.stdout.split() == ["False", "False"]
