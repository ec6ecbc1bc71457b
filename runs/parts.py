"""A Parquet dataset written in numbered parts, resumable and crash-safe.

Work is cut into chunks with fixed indices; chunk k becomes ``part-0000k.parquet``, written
to a temporary file and renamed into place, so a part either exists whole or not at all.
Rerunning skips the parts that exist: no row is lost or duplicated. ``manifest.json``
records what the dataset is; a rerun with different settings is refused instead of
mixing two datasets in one directory.
"""

from __future__ import annotations

import hashlib
import json
import os
import tempfile
from pathlib import Path
from typing import Any

import pyarrow as pa
import pyarrow.parquet as pq

from ..fileio import atomic_write_text

MANIFEST = "_manifest.json"  # leading underscore: pyarrow datasets skip it


def fingerprint(settings: dict[str, Any]) -> str:
    return hashlib.sha1(json.dumps(settings, sort_keys=True, default=str).encode()).hexdigest()


class PartWriter:
    def __init__(self, directory: str | Path, schema: pa.Schema, settings: dict[str, Any]):
        self.directory = Path(directory)
        self.schema = schema
        self.settings = settings
        self.key = fingerprint(settings)

    def open(self) -> PartWriter:
        """Create the directory and manifest, or check that an existing one matches."""
        manifest = self.directory / MANIFEST
        if manifest.is_file():
            existing = json.loads(manifest.read_text())
            if existing.get("fingerprint") != self.key:
                raise ValueError(
                    f"{self.directory} holds a different dataset (its _manifest.json has other "
                    "settings); choose another out= or move it away"
                )
            for stale in self.directory.glob(".part-*.tmp"):  # a killed run's unfinished part
                stale.unlink(missing_ok=True)
            return self
        self.directory.mkdir(parents=True, exist_ok=True)
        atomic_write_text(
            manifest,
            json.dumps({"fingerprint": self.key, "settings": self.settings}, indent=2, default=str),
        )
        return self

    def path(self, index: int) -> Path:
        return self.directory / f"part-{index:05d}.parquet"

    def done(self, index: int) -> bool:
        return self.path(index).is_file()

    def write(self, index: int, rows: list[dict[str, Any]]) -> None:
        table = pa.Table.from_pylist(rows, schema=self.schema)
        fd, tmp = tempfile.mkstemp(prefix=".part-", suffix=".tmp", dir=self.directory)
        os.close(fd)
        try:
            pq.write_table(table, tmp)
            os.replace(tmp, self.path(index))
        except BaseException:
            Path(tmp).unlink(missing_ok=True)
            raise

    def finish(self, **summary: Any) -> None:
        manifest = self.directory / MANIFEST
        data = json.loads(manifest.read_text()) | {"complete": True, **summary}
        atomic_write_text(manifest, json.dumps(data, indent=2, default=str))


def read_manifest(directory: str | Path) -> dict[str, Any]:
    path = Path(directory) / MANIFEST
    if not path.is_file():
        raise FileNotFoundError(f"{directory} is not a morphoplast dataset (no {MANIFEST})")
    return json.loads(path.read_text())


def read_parts(directory: str | Path, columns: list[str] | None = None):
    """The whole dataset as one pandas DataFrame (parts in index order)."""
    import pandas as pd

    parts = sorted(Path(directory).glob("part-*.parquet"))
    if not parts:
        return pd.DataFrame(columns=columns)
    return pd.concat(
        [pq.read_table(p, columns=columns).to_pandas() for p in parts], ignore_index=True
    )
