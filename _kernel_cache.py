"""numba's disk cache, one directory per version of the kernel sources.

numba keys a cached kernel on its own source file only (numba issue #1833): a kernel that
inlines code from another module (the rollouts inline the controller's lane operations,
the tests and benchmarks inline the rollouts) would go on running the old code after that
module changed, silently giving other bits. So at import the package hashes the sources of
its kernel packages (and the settings that change what they compile to) and points numba
at a cache directory named by that digest, ``<base>/morphoplast-numba-<digest>``
(``NUMBA_CACHE_DIR``): changed sources get a new, empty directory, and a process still
running older sources keeps writing into its own. Child processes (workers, commands run
by the tests) inherit the base and recompute the digest from their own sources.

The base is the ``NUMBA_CACHE_DIR`` the user set, else the package's ``__pycache__`` if it
is writable, else ``~/.cache/morphoplast``. Directories of other digests not used for a
day are deleted. With ``NUMBA_CACHE_DIR`` set by us, other numba code in the same process
caches there too.
"""

from __future__ import annotations

import hashlib
import os
import shutil
import sys
import time
from collections.abc import MutableMapping
from pathlib import Path

ROOT = Path(__file__).resolve().parent
KERNEL_PACKAGES = ("development", "envs", "evaluation", "plasticity")
KERNEL_MODULES = ("_jit.py", "aot_build.py")  # how kernels are compiled and built ahead of time
# environment that changes the compiled code
SETTINGS = ("MORPHOPLAST_SLOW_SUBNORMALS", "MORPHOPLAST_AVX512")
BASE_ENV = "MORPHOPLAST_NUMBA_CACHE_BASE"  # set once, inherited by child processes
PREFIX = "morphoplast-numba-"
KEEP_SECONDS = 24 * 3600  # other digests' directories unused for longer are deleted


def kernel_digest(root: Path = ROOT, environ: MutableMapping[str, str] = os.environ) -> str:
    """blake2b of the kernel packages' and modules' .py files (paths and contents) and
    ``SETTINGS``."""
    h = hashlib.blake2b(digest_size=12)
    for name in SETTINGS:
        h.update(f"{name}={environ.get(name)}\0".encode())
    paths = [root / name for name in KERNEL_MODULES if (root / name).is_file()]
    for package in KERNEL_PACKAGES:
        paths += sorted((root / package).rglob("*.py"))
    for path in paths:
        h.update(str(path.relative_to(root)).encode() + b"\0")
        h.update(path.read_bytes())
    return h.hexdigest()


def default_base(root: Path = ROOT) -> Path:
    """The package's ``__pycache__`` if it can be written, else ``~/.cache/morphoplast``."""
    tree = root / "__pycache__"
    try:
        tree.mkdir(exist_ok=True)
        if os.access(tree, os.W_OK):
            return tree
    except OSError:
        pass
    return Path.home() / ".cache" / "morphoplast"


def use_digest_cache_dir(root: Path = ROOT, environ: MutableMapping[str, str] = os.environ) -> Path:
    """Point numba's cache at this source version's directory (see the module notes)."""
    base = environ.get(BASE_ENV) or environ.get("NUMBA_CACHE_DIR") or str(default_base(root))
    environ[BASE_ENV] = base
    cache_dir = Path(base) / f"{PREFIX}{kernel_digest(root, environ)}"
    environ["NUMBA_CACHE_DIR"] = str(cache_dir)
    config = sys.modules.get("numba.core.config")
    if config is not None:  # numba imported already: it read the environment then
        config.CACHE_DIR = str(cache_dir)
    try:
        cache_dir.mkdir(parents=True, exist_ok=True)
        os.utime(cache_dir)  # "used now", for the pruning of other processes
        prune_other_digests(Path(base), keep=cache_dir.name)
    except OSError:  # numba reports an unusable cache directory itself
        pass
    return cache_dir


def prune_other_digests(base: Path, keep: str, now: float | None = None) -> list[Path]:
    """Delete the other digests' directories under ``base`` unused for ``KEEP_SECONDS``."""
    now = time.time() if now is None else now
    removed = []
    for path in base.glob(f"{PREFIX}*"):
        try:
            stale = path.name != keep and now - path.stat().st_mtime > KEEP_SECONDS
        except OSError:
            continue
        if stale:
            shutil.rmtree(path, ignore_errors=True)
            removed.append(path)
    return removed
