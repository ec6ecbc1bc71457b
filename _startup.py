"""What a command's start-up need not pay for.

numba's ``numba.np.arraymath``, which numba imports before it compiles or loads its first
kernel, checks at import that BLAS is there by ``import scipy.linalg.cython_blas``. That
runs the whole ``scipy.linalg`` package first, which clones numpy for the array API (and
with it imports ``numpy.f2py``): about 0.25 s of every command's start-up, for a check
whose only use is numba's ``np.dot`` and friends, which our kernels do not call.

``defer_scipy_linalg`` (called once by the package's ``__init__``) makes that one import
cheap: while ``numba.np.arraymath`` executes, ``scipy.linalg`` is a bare stand-in package
with the real package's path, so ``scipy.linalg.cython_blas`` (the real extension, a few
ms) loads without the package's ``__init__``. numba's check sees what it always saw (BLAS
there: the same ``np.dot``, ``np.convolve`` in any kernel). Afterwards the stand-in and
the extension are taken out of ``sys.modules`` again, so the first real ``import
scipy.linalg`` (statistics, or numba compiling a linear-algebra call) is the ordinary one.
If ``scipy.linalg`` is imported already, or scipy is absent, nothing is changed.
"""

from __future__ import annotations

import importlib.abc
import importlib.machinery
import importlib.util
import sys
import types
from contextlib import contextmanager

_NUMBA_ARRAYMATH = "numba.np.arraymath"


@contextmanager
def scipy_linalg_stand_in():
    """While inside, ``scipy.linalg`` is a bare package that can load its submodules."""
    if "scipy.linalg" in sys.modules:
        yield
        return
    try:
        import scipy

        spec = importlib.util.find_spec("scipy.linalg")  # imports scipy, not scipy.linalg
    except ImportError:
        yield
        return
    if spec is None or spec.submodule_search_locations is None:
        yield
        return
    stand_in = types.ModuleType("scipy.linalg")
    stand_in.__path__ = list(spec.submodule_search_locations)
    sys.modules["scipy.linalg"] = stand_in
    try:
        yield
    finally:
        for name in [n for n in sys.modules if n.split(".")[:2] == ["scipy", "linalg"]]:
            del sys.modules[name]
        if vars(scipy).get("linalg") is stand_in:  # vars: scipy's __getattr__ imports
            del scipy.linalg


class _StandInWhileExecuting(importlib.abc.Loader):
    """``loader``, run with ``scipy_linalg_stand_in`` around the module's execution."""

    def __init__(self, loader: importlib.abc.Loader):
        self.loader = loader

    def create_module(self, spec):
        return self.loader.create_module(spec)

    def exec_module(self, module) -> None:
        with scipy_linalg_stand_in():
            self.loader.exec_module(module)


class _NumbaArraymathFinder(importlib.abc.MetaPathFinder):
    """Finds ``numba.np.arraymath`` as usual, with the stand-in loader; then leaves."""

    def find_spec(self, name, path=None, target=None):
        if name != _NUMBA_ARRAYMATH:
            return None
        sys.meta_path.remove(self)
        spec = importlib.machinery.PathFinder.find_spec(name, path)
        if spec is not None and spec.loader is not None:
            spec.loader = _StandInWhileExecuting(spec.loader)
        return spec


def defer_scipy_linalg() -> None:
    """Install the finder, unless numba's check has run already (see the module notes)."""
    if _NUMBA_ARRAYMATH in sys.modules or "scipy.linalg" in sys.modules:
        return
    if not any(isinstance(f, _NumbaArraymathFinder) for f in sys.meta_path):
        sys.meta_path.insert(0, _NumbaArraymathFinder())
