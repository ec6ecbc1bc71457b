"""Crash-safe file writing (a file is replaced whole or not at all) and JSON checkpoints."""

from __future__ import annotations

import json
import os
import tempfile
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import TextIO


@contextmanager
def atomic_write(path: str | Path) -> Iterator[TextIO]:
    """Write ``path`` through a temporary file beside it, fsync'ed and renamed into place
    only on success: a kill or an error never leaves a half-written or clobbered file."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", dir=path.parent)
    try:
        with os.fdopen(fd, "w") as fh:
            yield fh
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def atomic_write_text(path: str | Path, text: str) -> None:
    with atomic_write(path) as fh:
        fh.write(text)


def save_json_checkpoint(path: Path, data: dict) -> None:
    """Atomic JSON checkpoint: written beside, then renamed over the old one."""
    atomic_write_text(path, json.dumps(data))


def _differences(stored, wanted, where: str = "") -> list[str]:
    """Where two identities differ, as 'key: stored -> wanted' lines."""
    if isinstance(stored, dict) and isinstance(wanted, dict):
        keys = list(dict.fromkeys([*stored, *wanted]))
        found = []
        for key in keys:
            found += _differences(stored.get(key), wanted.get(key), f"{where}{key}.")
        return found
    return [] if stored == wanted else [f"{where.rstrip('.')}: {stored!r} -> {wanted!r}"]


def load_json_checkpoint(path: Path, fmt: str, identity: dict) -> dict | None:
    """The checkpoint at ``path`` or None; refuses another format or another run (its
    ``identity``: whatever the run's result depends on)."""
    if not path.is_file():
        return None
    try:
        data = json.loads(path.read_text())
    except json.JSONDecodeError as exc:
        raise ValueError(
            f"checkpoint {path} is not valid JSON ({exc}); move it away to restart this run"
        ) from None
    if data.get("format") != fmt:
        raise ValueError(f"{path} is not a {fmt} file")
    stored = data.get("identity")
    if stored != identity:
        differ = _differences(stored, identity)
        raise ValueError(
            f"checkpoint {path} belongs to another run ({'; '.join(differ[:5])}); "
            "use another output directory"
        )
    return data
