"""numba's cache directory per version of the kernel sources (``morphoplast._kernel_cache``)."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

from morphoplast._kernel_cache import (
    BASE_ENV,
    KEEP_SECONDS,
    PREFIX,
    prune_other_digests,
    use_digest_cache_dir,
)


def _tree(tmp_path):
    (tmp_path / "evaluation" / "controller").mkdir(parents=True)
    (tmp_path / "evaluation" / "controller" / "lanes.py").write_text("LANES = 16\n")
    (tmp_path / "evaluation" / "rollout.py").write_text("from .controller import lanes\n")
    (tmp_path / "runs").mkdir()
    (tmp_path / "runs" / "cli.py").write_text("# not a kernel package\n")
    return tmp_path


def test_a_changed_kernel_source_gets_a_new_cache_directory(tmp_path):
    root = _tree(tmp_path)
    env = {}
    first = use_digest_cache_dir(root, env)
    assert env["NUMBA_CACHE_DIR"] == str(first) and first.is_dir()
    assert first.parent == root / "__pycache__" and first.name.startswith(PREFIX)
    (root / "runs" / "cli.py").write_text("# edited, still no kernel\n")
    assert use_digest_cache_dir(root, env) == first
    # lanes.py is inlined into rollout.py's kernels: numba alone would keep their cache
    (root / "evaluation" / "controller" / "lanes.py").write_text("LANES = 8\n")
    second = use_digest_cache_dir(root, env)
    assert second != first and second.parent == first.parent
    assert env["NUMBA_CACHE_DIR"] == str(second)
    assert first.is_dir()  # a process still running the old sources keeps its directory
    (root / "_jit.py").write_text("# how kernels compile, and what the AOT build loads\n")
    assert use_digest_cache_dir(root, env) not in (first, second)


def test_a_setting_that_changes_the_compiled_code_gets_its_own_directory(tmp_path):
    root = _tree(tmp_path)
    plain = use_digest_cache_dir(root, {})
    forced = use_digest_cache_dir(root, {"MORPHOPLAST_SLOW_SUBNORMALS": "1"})
    assert plain != forced


def test_the_users_cache_directory_is_the_base(tmp_path):
    root = _tree(tmp_path)
    env = {"NUMBA_CACHE_DIR": str(tmp_path / "mine")}
    got = use_digest_cache_dir(root, env)
    assert got.parent == tmp_path / "mine" and env[BASE_ENV] == str(tmp_path / "mine")
    # a child process inherits both variables and derives the same directory
    assert use_digest_cache_dir(root, dict(env)) == got


def test_other_digests_unused_for_a_day_are_deleted(tmp_path):
    now = 1e9
    for name, age in (("a", 10), ("b", KEEP_SECONDS + 10), ("c", KEEP_SECONDS + 10)):
        d = tmp_path / f"{PREFIX}{name}"
        d.mkdir()
        (d / "x.nbi").write_bytes(b"")
        os.utime(d, (now - age, now - age))
    removed = prune_other_digests(tmp_path, keep=f"{PREFIX}c", now=now)
    assert removed == [tmp_path / f"{PREFIX}b"]
    assert sorted(p.name for p in tmp_path.iterdir()) == [f"{PREFIX}a", f"{PREFIX}c"]


def test_importing_the_package_points_numba_at_the_digest_directory(tmp_path):
    code = "import morphoplast, numba; print(numba.config.CACHE_DIR)"
    env = {k: v for k, v in os.environ.items() if k not in ("NUMBA_CACHE_DIR", BASE_ENV)}
    env["NUMBA_CACHE_DIR"] = str(tmp_path)
    out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True)
    got = Path(out.stdout.strip())
    assert got.parent == tmp_path and got.name.startswith(PREFIX), out.stderr
