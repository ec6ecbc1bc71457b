"""Shared test helpers: the golden data produced by the published reference."""

import gzip
import json
from functools import cache
from pathlib import Path

import pytest

GOLDEN_DIR = Path(__file__).resolve().parents[1].parent / "shared" / "golden"


@cache
def load_golden(name: str) -> tuple[dict, ...]:
    """All records of ``../shared/golden/<name>.jsonl.gz``; a missing file fails loudly."""
    path = GOLDEN_DIR / f"{name}.jsonl.gz"
    if not path.is_file():
        pytest.fail(
            f"golden data missing: {path} (the tests need ../shared/golden beside the repo)"
        )
    with gzip.open(path, "rt") as fh:
        return tuple(json.loads(line) for line in fh if line.strip())
