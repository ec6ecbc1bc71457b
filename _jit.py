"""Compiled kernels without numba at run time, when an ahead-of-time build matches.

``njit`` is ``numba.njit`` deferred: it returns a :class:`Kernel`, and numba is imported
only when a kernel is first called, not when its module is. Called from Python, a kernel
runs its ahead-of-time (AOT) build if ``morphoplast compile`` (``aot_build.py``) made one
for these sources, this CPU and exactly these argument types; otherwise it runs numba's
JIT dispatcher, as an ``@numba.njit`` function would. The AOT build is numba's own code
for the same functions (numba.pycc, with the JIT's CPU features), so it computes the
same bits; what it saves is numba itself: importing it and building its typing and
lowering registries before the first kernel runs (about 0.5 s of every command).

Inside numba-compiled code a kernel is its dispatcher: numba types it through
``_numba_type_`` and inlines ``inline="always"`` kernels through ``targetoptions`` and
``py_func``, as it does a dispatcher. The rest of what kernel modules take from numba is
deferred the same way, so that importing them does not import numba: ``intrinsic`` and
``overload`` (registered when numba is first needed), ``lazy_module`` (``types``,
``cgutils``, ... for the code generators, which run only while numba compiles) and
``on_numba`` (e.g. binding a C symbol with llvmlite before any kernel is compiled or
loaded from numba's cache).

The build lives beside numba's cache, ``$NUMBA_CACHE_DIR/aot-<cpu>/`` (that directory is
already named by the kernel sources' digest, ``_kernel_cache.py``): an extension module
and ``index.json``, which maps each kernel's qualified name to the argument-type keys it
was built for. ``MORPHOPLAST_AOT=0`` turns the builds off (the JIT runs everything).
"""

from __future__ import annotations

import hashlib
import importlib
import importlib.machinery
import importlib.util
import json
import os
import platform
import sys
import threading
from pathlib import Path
from typing import Any

import numpy as np

AOT_MODULE = "morphoplast_aot"
INDEX = "index.json"
DISABLE_ENV = "MORPHOPLAST_AOT"

_KERNELS: dict[str, Kernel] = {}  # qualified name -> kernel, in definition order
# private symbols the kernels call, registered with llvmlite for the JIT: symbol ->
# (C library function, C return type, number of arguments); the AOT build defines them
C_FUNCTIONS: dict[str, tuple[str, str, int]] = {}
_aot_table: dict[str, dict[tuple, Any]] | None = None  # loaded at the first call
_on_numba: list = []  # hooks waiting for numba's first use, in registration order
_numba_ready = False  # every hook has run
_hooks_lock = threading.RLock()  # reentrant: a hook may itself need numba()


def numba() -> Any:
    """The numba module; the first time, after running every ``on_numba`` hook."""
    global _numba_ready
    import numba as numba_module

    if not _numba_ready:
        with _hooks_lock:
            while _on_numba:
                _on_numba.pop(0)()
            _numba_ready = True
    return numba_module


def on_numba(hook: Any) -> Any:
    """Run ``hook()`` when numba is first needed (now, if it has been already)."""
    with _hooks_lock:
        if not _numba_ready:
            _on_numba.append(hook)
            return hook
    hook()
    return hook


class LazyModule:
    """A module imported at its first attribute (after ``numba()``): for the names kernel
    modules use only while numba compiles. numba types it as the module itself."""

    def __init__(self, name: str) -> None:
        self._name = name
        self._module: Any = None

    def _load(self) -> Any:
        if self._module is None:
            numba()
            self._module = importlib.import_module(self._name)
        return self._module

    def __getattr__(self, attr: str) -> Any:
        if attr.startswith("__"):
            raise AttributeError(attr)
        return getattr(self._load(), attr)

    @property
    def _numba_type_(self) -> Any:
        return numba().types.Module(self._load())


def lazy_module(name: str) -> LazyModule:
    return LazyModule(name)


class DeferredIntrinsic:
    """``numba.extending.intrinsic(fn)``, made when numba first types a call to it."""

    def __init__(self, fn: Any, options: dict[str, Any]) -> None:
        self.fn = fn
        self.options = options
        self.__name__ = fn.__name__
        self.__doc__ = fn.__doc__
        self._type: Any = None

    @property
    def _numba_type_(self) -> Any:
        if self._type is None:
            numba()
            from numba.core.registry import cpu_target
            from numba.extending import intrinsic

            made = intrinsic(**self.options)(self.fn) if self.options else intrinsic(self.fn)
            cpu_target.typing_context.refresh()  # take in the template just registered
            self._type = cpu_target.typing_context.resolve_value_type(made)
        return self._type

    def __repr__(self) -> str:
        return f"<morphoplast intrinsic {self.fn.__module__}.{self.__name__}>"


def intrinsic(fn: Any = None, **options: Any) -> Any:
    """``numba.extending.intrinsic``, deferred: ``@intrinsic`` or ``@intrinsic(**options)``."""
    if fn is None:
        return lambda f: DeferredIntrinsic(f, options)
    return DeferredIntrinsic(fn, options)


def overload(func: Any, **options: Any) -> Any:
    """``numba.extending.overload(func)``, registered when numba is first needed."""

    def register(impl: Any) -> Any:
        def hook() -> None:
            from numba.extending import overload as numba_overload

            numba_overload(func, **options)(impl)

        on_numba(hook)
        return impl

    return register


_recording: dict[Kernel, dict[tuple, tuple]] | None = None  # while a build records


def njit(*args: Any, **options: Any) -> Any:
    """``numba.njit``, deferred: ``@njit``, ``@njit(**options)`` (no eager signatures)."""
    if len(args) == 1 and callable(args[0]) and not options:
        return Kernel(args[0], {})
    if args:
        raise TypeError("morphoplast njit takes options only (no eager signatures)")
    return lambda py_func: Kernel(py_func, options)


class Kernel:
    """A deferred ``numba.njit`` function: its AOT build or numba's dispatcher."""

    def __init__(self, py_func: Any, options: dict[str, Any]) -> None:
        self.py_func = py_func
        self.options = options
        self.qualname = f"{py_func.__module__}.{py_func.__qualname__}"
        self.__name__ = py_func.__name__
        self.__qualname__ = py_func.__qualname__
        self.__module__ = py_func.__module__
        self.__doc__ = py_func.__doc__
        self.__wrapped__ = py_func
        self._dispatcher: Any = None
        self._aot: dict[tuple, Any] | None = None
        if "<locals>" not in self.qualname:  # module-level: found again by name
            _KERNELS[self.qualname] = self

    @property
    def dispatcher(self) -> Any:
        """numba's dispatcher of ``py_func`` (importing numba the first time)."""
        if self._dispatcher is None:
            self._dispatcher = numba().njit(**self.options)(self.py_func)
        return self._dispatcher

    @property
    def _numba_type_(self) -> Any:  # what numba's typeof answers for a kernel
        return numba().typeof(self.dispatcher)

    def __call__(self, *args: Any, **kwargs: Any) -> Any:
        if _recording is not None and not kwargs:
            record(self, args)
        elif not kwargs:
            if self._aot is None:
                self._aot = aot_table().get(self.qualname, {})
            if self._aot:
                compiled = self._aot.get(argument_key(args))
                if compiled is not None:
                    return compiled(*args)
        return self.dispatcher(*args, **kwargs)

    def __getattr__(self, name: str) -> Any:  # signatures, overloads, targetoptions, ...
        if name.startswith("__"):
            raise AttributeError(name)
        return getattr(self.dispatcher, name)

    def __reduce__(self) -> tuple:  # pickled by name, like a function
        return (kernel_named, (self.qualname,))

    def __repr__(self) -> str:
        return f"<morphoplast kernel {self.qualname}>"


def kernel_named(qualname: str) -> Kernel:
    """The module-level kernel ``qualname`` (importing its module)."""
    if qualname not in _KERNELS:
        module, _, _ = qualname.rpartition(".")
        while module and module not in sys.modules:
            try:
                importlib.import_module(module)
            except ImportError:
                module = module.rpartition(".")[0]
    return _KERNELS[qualname]


def _array_key(x: np.ndarray) -> str:
    f = x.flags
    layout = "C" if f.c_contiguous else "F" if f.f_contiguous else "A"
    access = ("w" if f.writeable else "r") + ("" if f.aligned else "u")
    return f"{x.dtype.str}/{x.ndim}{layout}{access}"


def argument_key(args: tuple) -> tuple | None:
    """What numba's typeof would tell apart of ``args``, in plain Python (None: a kind of
    argument the AOT builds do not take)."""
    key = []
    for x in args:
        k = _value_key(x)
        if k is None:
            return None
        key.append(k)
    return tuple(key)


# an array's key by (dtype, ndim, its flags that the key reads): the key costs about a
# third of a microsecond to make, per array argument of every call from Python
_ARRAY_KEYS: dict[tuple, str] = {}
_KEY_FLAGS = 0x1 | 0x2 | 0x100 | 0x400  # C and F contiguous, aligned, writeable


def _value_key(x: Any) -> str | None:
    t = type(x)
    if t is np.ndarray:
        memo = (x.dtype, x.ndim, x.flags.num & _KEY_FLAGS)
        key = _ARRAY_KEYS.get(memo)
        if key is None:
            key = _ARRAY_KEYS[memo] = _array_key(x)
        return key
    if t is float:
        return "float"
    if t is bool:
        return "bool"
    if x is None:
        return "none"
    if t is int:
        return "int" if -(2**63) <= x < 2**63 else None
    if isinstance(x, np.generic):
        return x.dtype.str if x.dtype.kind in "biuf" else None
    if isinstance(x, tuple) and (t is tuple or hasattr(t, "_fields")):  # tasks' tags
        items = [_value_key(v) for v in x]
        if None in items:
            return None
        name = "" if t is tuple else f"{t.__module__}.{t.__qualname__}"
        return f"{name}({','.join(items)})"
    return None


def c_function(symbol: str, name: str, c_type: str = "double", n_args: int = 1) -> str:
    """The C math library's ``name`` (``c_type`` of ``n_args`` ``c_type``s) under the private
    ``symbol``, which LLVM knows nothing of (it never folds or vectorises the call): bound
    with llvmlite when numba is first needed, before any kernel calling it is compiled or
    loaded from the cache, and defined in C by the ahead-of-time build. Returns ``symbol``."""
    import ctypes
    import ctypes.util

    libm = ctypes.CDLL(ctypes.util.find_library("m"))
    address = ctypes.cast(getattr(libm, name), ctypes.c_void_p).value
    C_FUNCTIONS[symbol] = (name, c_type, n_args)

    @on_numba
    def bind() -> None:
        import llvmlite.binding as llvm

        llvm.add_symbol(symbol, address)

    return symbol


def record(kernel: Kernel, args: tuple) -> None:
    """Note, for the build, the argument types ``kernel`` is called with from Python."""
    key = argument_key(args)
    if key is not None and _recording is not None:
        typeof = numba().typeof
        _recording.setdefault(kernel, {})[key] = tuple(typeof(a) for a in args)


def cpu_key() -> str:
    """This CPU, for the build's directory: a digest of its model and feature flags."""
    text = platform.machine() + platform.processor()
    try:
        with open("/proc/cpuinfo") as f:
            lines = [ln for ln in f.read(1 << 16).splitlines() if ":" in ln]
        seen = set()
        for line in lines:  # the first processor's model and flags
            name = line.split(":", 1)[0].strip()
            if name in ("model name", "flags", "Features", "CPU part") and name not in seen:
                seen.add(name)
                text += line
    except OSError:
        pass
    return hashlib.blake2b(text.encode(), digest_size=6).hexdigest()


def aot_dir() -> Path:
    """Where this source version's build for this CPU is (or would be)."""
    return Path(os.environ.get("NUMBA_CACHE_DIR", ".")) / f"aot-{cpu_key()}"


def aot_table() -> dict[str, dict[tuple, Any]]:
    """{kernel qualname: {argument key: compiled function}} of the build, if any."""
    global _aot_table
    if _aot_table is None:
        _aot_table = {}
        if os.environ.get(DISABLE_ENV, "1") != "0":
            _aot_table = load_build(aot_dir())
    return _aot_table


def load_build(directory: Path) -> dict[str, dict[tuple, Any]]:
    """The build in ``directory`` ({} if there is none, or it cannot be loaded)."""
    try:
        index = json.loads((directory / INDEX).read_text())
        path = directory / index["module"]
        loader = importlib.machinery.ExtensionFileLoader(AOT_MODULE, str(path))
        spec = importlib.util.spec_from_file_location(AOT_MODULE, path, loader=loader)
        module = importlib.util.module_from_spec(spec)
        loader.exec_module(module)
    except (OSError, ValueError, KeyError, ImportError):
        return {}
    return {
        qualname: {tuple(key): getattr(module, symbol) for key, symbol in entries}
        for qualname, entries in index["kernels"].items()
    }


def forget_build() -> None:
    """Load the build again at the next call (after a build, or in tests)."""
    global _aot_table
    _aot_table = None
    for kernel in _KERNELS.values():
        kernel._aot = None
