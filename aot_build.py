"""``morphoplast compile``: build the kernels a command calls ahead of time (``_jit.py``).

A build runs each chosen command's typical work once through numba's JIT, recording
every kernel called from Python with the argument types it got, then compiles those
kernels for exactly those types into one extension module with ``numba.pycc``. Each
export is a one-line entry that calls the kernel's own dispatcher, so the kernel is
compiled with its own options (error model, inlining; pycc's exports would otherwise
take pycc's defaults), and for this CPU's features as the JIT sees them (pycc's
``host`` would take the CPU model's default features). The module and its index are
written to a temporary directory, which is then renamed into place: a process that loads
a build sees a complete one or none.
"""

from __future__ import annotations

import json
import os
import shutil
import tempfile
import warnings
from collections.abc import Callable, Iterable
from contextlib import contextmanager
from pathlib import Path

from . import _jit


def warm_up_develop() -> None:
    """Development, the controller read off it and its JSON line, for small and larger
    grids."""
    from .development import controller_network, develop, random_genome

    for seed, size in ((1, 10), (34, 10), (2, 20)):  # seed 34's adds self-loops (finish)
        connections = develop(random_genome(seed, size, size), limits=None)
        controller_network(connections, 4, 2).to_json()


def evaluable_genome_json(task: str) -> str:
    """A random genome whose network ``task`` can evaluate (the first of seeds 0, 1, ..)."""
    from .development import grow_network, random_genome
    from .envs.tasks import task_spec
    from .evaluation.evaluator import is_evaluable

    spec = task_spec(task)
    for seed in range(1000):
        genome = random_genome(seed, 10, 10)
        if is_evaluable(grow_network(genome, spec.obs_dim, spec.n_actions), spec):
            return genome.to_json()
    raise RuntimeError(f"no evaluable random genome for {task!r}")


def warm_up_evaluate() -> None:
    """``morphoplast evaluate`` on CartPole and Acrobot: frozen, plastic, OFF->ON, with and
    without the |dw| sums, the published backend and the fast one."""
    from .runs.cli import main

    settings = [
        [],
        ["eta=[0.0,0.1]", "decay=[0.01]", "protocol=off_on"],
        ["eta=[0.1]", "decay=[0.01]", "weight_changes=false", "backend=fast"],
    ]
    with tempfile.TemporaryDirectory() as tmp:
        for task in ("cartpole", "acrobot"):
            genome = Path(tmp, f"{task}.json")
            genome.write_text(evaluable_genome_json(task))
            for extra in settings:
                argv = [f"input={genome}", f"out={Path(tmp, 'out.jsonl')}", f"task={task}"]
                if main(["evaluate", *argv, "seeds=[1,2]", *extra]) != 0:
                    raise RuntimeError(f"the evaluate warm-up failed: {task} {extra}")


WARM_UPS: dict[str, Callable[[], None]] = {
    "develop": warm_up_develop,
    "evaluate": warm_up_evaluate,
}


def c_functions_source() -> str:
    """C definitions of the private symbols the kernels call (``_jit.C_FUNCTIONS``): what
    the JIT binds with llvmlite, the AOT build links."""
    lines = ["#include <math.h>"]
    for symbol, (name, c_type, n_args) in sorted(_jit.C_FUNCTIONS.items()):
        params = ", ".join(f"{c_type} a{i}" for i in range(n_args))
        args = ", ".join(f"a{i}" for i in range(n_args))
        lines.append(f"{c_type} {symbol}({params}) {{ return {name}({args}); }}")
    return "\n".join(lines) + "\n"


def extension_builder(directory: Path):
    """numba.pycc's builder of the extension module, with the C functions linked in."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # numba.pycc's deprecation notice
        from numba.pycc import CC

    c_source = directory / "c_functions.c"
    c_source.write_text(c_functions_source())

    class Builder(CC):
        def _get_mixin_sources(self):
            return [*super()._get_mixin_sources(), str(c_source)]

        def _get_extra_ldflags(self):
            return [*super()._get_extra_ldflags(), "-lm"]

    builder = Builder(_jit.AOT_MODULE)
    builder.target_cpu = "host"
    builder.output_dir = str(directory)
    return builder


@contextmanager
def recording() -> Iterable[dict]:
    """While inside, kernels called from Python run on the JIT and note their types."""
    _jit._recording = calls = {}
    try:
        yield calls
    finally:
        _jit._recording = None


@contextmanager
def host_features():
    """pycc's ``host`` CPU with the features the JIT compiles for (e.g. a VM's CPU model
    may name features the VM does not offer)."""
    from numba.core import codegen

    aot = codegen.AOTCPUCodegen
    original = aot._customize_tm_features
    aot._customize_tm_features = lambda self: self._get_host_cpu_features()
    try:
        yield
    finally:
        aot._customize_tm_features = original


def entry_function(kernel: _jit.Kernel, arity: int) -> Callable:
    """``def entry(a0, ..): return kernel(a0, ..)``: what pycc compiles for ``kernel``."""
    names = ", ".join(f"a{i}" for i in range(arity))
    namespace = {"kernel": kernel}
    exec(f"def entry({names}):\n    return kernel({names})\n", namespace)
    return namespace["entry"]


def check_commands(commands: Iterable[str]) -> None:
    """A ValueError naming any of ``commands`` that has no ahead-of-time build."""
    unknown = sorted(set(commands) - set(WARM_UPS))
    if unknown:
        raise ValueError(f"no ahead-of-time build for {unknown}; known: {sorted(WARM_UPS)}")


def build(commands: Iterable[str] = tuple(WARM_UPS), directory: Path | None = None) -> Path:
    """Build the kernels of ``commands`` into ``directory`` (default: this source version's
    and CPU's, where the commands look). Returns the directory."""
    check_commands(commands)
    directory = Path(directory) if directory is not None else _jit.aot_dir()
    with recording() as calls:
        for command in commands:
            WARM_UPS[command]()
    directory.parent.mkdir(parents=True, exist_ok=True)
    staging = Path(tempfile.mkdtemp(prefix=".aot-", dir=directory.parent))
    try:
        cc = extension_builder(staging)
        index: dict[str, list] = {}
        for kernel, types_of in sorted(calls.items(), key=lambda item: item[0].qualname):
            for key, argtypes in sorted(types_of.items()):
                symbol = f"k{sum(map(len, index.values()))}"
                signature = kernel.dispatcher.overloads[argtypes].signature
                cc.export(symbol, signature)(entry_function(kernel, len(argtypes)))
                index.setdefault(kernel.qualname, []).append([list(key), symbol])
        with host_features():
            cc.compile()
        (module,) = [p.name for p in staging.iterdir() if p.name.startswith(_jit.AOT_MODULE)]
        (staging / _jit.INDEX).write_text(
            json.dumps({"module": module, "kernels": index}, indent=1)
        )
        if directory.exists():
            shutil.rmtree(directory)
        try:
            os.replace(staging, directory)
        except OSError:  # another build landed there meanwhile: keep that one
            if not (directory / _jit.INDEX).is_file():
                raise
    finally:
        shutil.rmtree(staging, ignore_errors=True)
    _jit.forget_build()
    return directory
