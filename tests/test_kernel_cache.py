"""The guard against stale numba caches (``morphoplast._kernel_cache``)."""

from __future__ import annotations

from morphoplast._kernel_cache import drop_stale_kernel_caches


def _tree(tmp_path):
    (tmp_path / "evaluation" / "controller").mkdir(parents=True)
    (tmp_path / "evaluation" / "controller" / "lanes.py").write_text("LANES = 16\n")
    (tmp_path / "evaluation" / "rollout.py").write_text("from .controller import lanes\n")
    for d in ("evaluation/__pycache__", "tests/__pycache__", "__pycache__"):
        (tmp_path / d).mkdir(parents=True, exist_ok=True)
    return tmp_path


def _cache(tmp_path):
    files = [
        tmp_path / "evaluation/__pycache__/rollout._run_batch-1.py311.nbi",
        tmp_path / "evaluation/__pycache__/rollout._run_batch-1.py311.1.nbc",
        tmp_path / "tests/__pycache__/test_controller._iteration-9.py311.nbi",
    ]
    for f in files:
        f.write_bytes(b"cached")
    return files


def test_caches_survive_while_the_kernel_sources_stay_the_same(tmp_path, monkeypatch):
    monkeypatch.delenv("NUMBA_CACHE_DIR", raising=False)
    root = _tree(tmp_path)
    stamp = root / "__pycache__" / "numba-kernels.digest"
    assert drop_stale_kernel_caches(root, stamp)  # no digest recorded yet
    files = _cache(root)
    assert not drop_stale_kernel_caches(root, stamp)
    assert all(f.exists() for f in files)
    (root / "runs").mkdir()
    (root / "runs" / "cli.py").write_text("# not a kernel package\n")
    assert not drop_stale_kernel_caches(root, stamp)
    assert all(f.exists() for f in files)


def test_a_changed_kernel_source_drops_every_cached_kernel(tmp_path, monkeypatch):
    monkeypatch.delenv("NUMBA_CACHE_DIR", raising=False)
    root = _tree(tmp_path)
    stamp = root / "__pycache__" / "numba-kernels.digest"
    drop_stale_kernel_caches(root, stamp)
    files = _cache(root)
    # lanes.py is inlined into rollout.py's kernel: numba alone would keep that cache
    (root / "evaluation" / "controller" / "lanes.py").write_text("LANES = 8\n")
    assert drop_stale_kernel_caches(root, stamp)
    assert not any(f.exists() for f in files)
    files = _cache(root)
    assert not drop_stale_kernel_caches(root, stamp)  # rebuilt caches are kept
    assert all(f.exists() for f in files)


def test_a_setting_that_changes_the_compiled_code_drops_the_caches(tmp_path, monkeypatch):
    monkeypatch.delenv("NUMBA_CACHE_DIR", raising=False)
    monkeypatch.delenv("MORPHOPLAST_SLOW_SUBNORMALS", raising=False)
    root = _tree(tmp_path)
    stamp = root / "__pycache__" / "numba-kernels.digest"
    drop_stale_kernel_caches(root, stamp)
    files = _cache(root)
    monkeypatch.setenv("MORPHOPLAST_SLOW_SUBNORMALS", "1")
    assert drop_stale_kernel_caches(root, stamp)
    assert not any(f.exists() for f in files)


def test_a_user_cache_directory_is_left_to_the_user(tmp_path, monkeypatch):
    root = _tree(tmp_path)
    stamp = root / "__pycache__" / "numba-kernels.digest"
    files = _cache(root)
    monkeypatch.setenv("NUMBA_CACHE_DIR", str(tmp_path / "elsewhere"))
    assert not drop_stale_kernel_caches(root, stamp)
    assert all(f.exists() for f in files) and not stamp.exists()
