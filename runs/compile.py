"""``morphoplast compile``: the ahead-of-time build of the commands' kernels (``aot_build``)."""

from __future__ import annotations

import json
import sys
import time

from omegaconf import DictConfig

from .errors import UsageError


def compile_command(cfg: DictConfig) -> int:
    from .. import _jit, aot_build

    commands = list(cfg.commands)
    try:
        aot_build.check_commands(commands)
    except ValueError as exc:  # a usage error, before the build's own failures below
        raise UsageError(f"commands: {exc}") from None
    start = time.perf_counter()
    try:
        directory = aot_build.build(commands)
    except Exception as exc:  # no C compiler, no setuptools, a full disk: say which
        print(f"compile: the build failed ({type(exc).__name__}: {exc}); the commands "
              "keep running on numba's JIT", file=sys.stderr)  # fmt: skip
        return 1
    index = json.loads((directory / _jit.INDEX).read_text())
    n = sum(map(len, index["kernels"].values()))
    print(
        f"compile: {n} kernel signature(s) of {', '.join(commands)} built in "
        f"{time.perf_counter() - start:.0f} s into {directory}"
    )
    return 0
