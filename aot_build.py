"""``morphoplast compile``: build the kernels a command calls ahead of time (``_jit.py``).

A build runs each chosen command's typical work once through numba's JIT, recording
every kernel called from Python with the argument types it got, then compiles those
kernels for exactly those types into one extension module with ``numba.pycc``. Each
export is a one-line entry that calls the kernel's own dispatcher, so the kernel is
compiled with its own options (error model, inlining; pycc's exports would otherwise
take pycc's defaults), and for this CPU's features as the JIT sees them (pycc's
``host`` would take the CPU model's default features). The module is written to a
temporary directory and moved into place whole, with its index last: a process that
loads a build sees a complete one or none.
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
    """Development and the controller read off it, for small and larger grids."""
    from .development import controller_network, develop, random_genome

    for seed, size in ((1, 10), (2, 20)):
        connections = develop(random_genome(seed, size, size), limits=None)
        controller_network(connections, 4, 2)


WARM_UPS: dict[str, Callable[[], None]] = {"develop": warm_up_develop}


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


def build(commands: Iterable[str] = tuple(WARM_UPS), directory: Path | None = None) -> Path:
    """Build the kernels of ``commands`` into ``directory`` (default: this source version's
    and CPU's, where the commands look). Returns the directory."""
    unknown = sorted(set(commands) - set(WARM_UPS))
    if unknown:
        raise ValueError(f"no ahead-of-time build for {unknown}; known: {sorted(WARM_UPS)}")
    directory = Path(directory) if directory is not None else _jit.aot_dir()
    with recording() as calls:
        for command in commands:
            WARM_UPS[command]()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # numba.pycc's deprecation notice
        from numba.pycc import CC
    cc = CC(_jit.AOT_MODULE)
    cc.target_cpu = "host"
    index: dict[str, list] = {}
    for kernel, types_of in sorted(calls.items(), key=lambda item: item[0].qualname):
        for key, argtypes in sorted(types_of.items()):
            symbol = f"k{sum(map(len, index.values()))}"
            signature = kernel.dispatcher.overloads[argtypes].signature
            cc.export(symbol, signature)(entry_function(kernel, len(argtypes)))
            index.setdefault(kernel.qualname, []).append([list(key), symbol])
    directory.parent.mkdir(parents=True, exist_ok=True)
    staging = Path(tempfile.mkdtemp(prefix=".aot-", dir=directory.parent))
    try:
        cc.output_dir = str(staging)
        with host_features():
            cc.compile()
        (module,) = [p.name for p in staging.iterdir() if p.name.startswith(_jit.AOT_MODULE)]
        (staging / _jit.INDEX).write_text(
            json.dumps({"module": module, "kernels": index}, indent=1)
        )
        if directory.exists():
            shutil.rmtree(directory)
        os.replace(staging, directory)
    finally:
        shutil.rmtree(staging, ignore_errors=True)
    _jit.forget_build()
    return directory
