"""Drop numba's cached kernels when any kernel source changes.

numba keys a cached kernel on its own source file only (numba issue #1833): a kernel that
inlines code from another module (the rollouts inline the controller's lane operations,
the tests and benchmarks inline the rollouts) would go on running the old code after that
module changed, silently giving other bits. So at import the package hashes the sources of
its kernel packages (and the settings that change what they compile to); when the digest
differs from the one recorded with the caches, every cached kernel of the tree is deleted
(they are rebuilt on first use) and the new digest recorded.

This covers numba's default in-tree caches (``__pycache__`` beside the sources: a clone or
an editable install). A read-only install caches in numba's user-wide directory, keyed on
installed files that only change all together; with ``NUMBA_CACHE_DIR`` set and sources
edited in place, clear that directory after pulling changes.
"""

from __future__ import annotations

import hashlib
import os
from pathlib import Path

ROOT = Path(__file__).resolve().parent
KERNEL_PACKAGES = ("development", "envs", "evaluation", "plasticity")
CACHED_TREES = ("", *KERNEL_PACKAGES, "evo", "runs", "tests", "benchmarks")
SETTINGS = ("MORPHOPLAST_SLOW_SUBNORMALS",)  # environment that changes the compiled code
STAMP = ROOT / "__pycache__" / "numba-kernels.digest"


def kernel_digest(root: Path = ROOT) -> str:
    """blake2b of the kernel packages' .py files (paths and contents) and ``SETTINGS``."""
    h = hashlib.blake2b(digest_size=16)
    for name in SETTINGS:
        h.update(f"{name}={os.environ.get(name)}\0".encode())
    for package in KERNEL_PACKAGES:
        for path in sorted((root / package).rglob("*.py")):
            h.update(str(path.relative_to(root)).encode() + b"\0")
            h.update(path.read_bytes())
    return h.hexdigest()


def cached_kernel_files(root: Path = ROOT) -> list[Path]:
    """numba's index and object files in the tree's ``__pycache__`` directories."""
    found = []
    for tree in CACHED_TREES:
        top = root / tree
        if tree == "":
            dirs = [top / "__pycache__"]
        else:
            dirs = [d for d in top.rglob("__pycache__") if d.is_dir()] if top.is_dir() else []
        for d in dirs:
            found += [*d.glob("*.nbi"), *d.glob("*.nbc")]
    return found


def drop_stale_kernel_caches(root: Path = ROOT, stamp: Path = STAMP) -> bool:
    """Delete the tree's cached kernels if the sources changed since they were built;
    True if it did. A tree it cannot write (an installed package) is left as it is, and so
    is everything under ``NUMBA_CACHE_DIR`` (numba then keeps no caches in the tree)."""
    if os.environ.get("NUMBA_CACHE_DIR"):
        return False
    digest = kernel_digest(root)
    try:
        if stamp.read_text() == digest:
            return False
    except OSError:
        pass
    for path in cached_kernel_files(root):
        try:
            path.unlink()
        except OSError:  # gone already (another process), or not ours to delete
            pass
    try:
        stamp.parent.mkdir(exist_ok=True)
        tmp = stamp.with_name(f"{stamp.name}.{os.getpid()}.tmp")
        tmp.write_text(digest)
        tmp.replace(stamp)
    except OSError:
        pass
    return True
