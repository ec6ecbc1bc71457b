"""Reading genome inputs and writing JSONL outputs for the command-line tools.

An input FILE is one genome JSON document (a bare genome or an object carrying it under
``"genome"``) or JSON Lines of either. Each line is parsed on its own, so one bad line
becomes an error record in place and the rest still run.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any, TextIO

from ..development.genome import Genome, GenomeError


class InputError(ValueError):
    """An input file that cannot be read at all (missing, empty, not JSON)."""


def read_records(path: str | Path) -> list[tuple[int, dict[str, Any] | Exception]]:
    """(line number, parsed object or the error) for every record of ``path``, in order.

    A file holding one pretty-printed JSON object counts as a single record (line 1).
    """
    path = Path(path)
    if not path.is_file():
        raise InputError(f"input file not found: {path}")
    text = path.read_text()
    if not text.strip():
        raise InputError(f"input file is empty: {path}")
    try:
        whole = json.loads(text)
    except json.JSONDecodeError:
        whole = None
    if isinstance(whole, dict):
        return [(1, whole)]
    if whole is not None and not isinstance(whole, dict):
        if isinstance(whole, list):
            return [(i + 1, _as_object(item)) for i, item in enumerate(whole)]
        return [(1, _as_object(whole))]
    records: list[tuple[int, dict[str, Any] | Exception]] = []
    for number, line in enumerate(text.splitlines(), start=1):
        if not line.strip():
            continue
        try:
            records.append((number, _as_object(json.loads(line))))
        except json.JSONDecodeError as exc:
            records.append(
                (number, GenomeError(f"malformed JSON: {exc.msg} at column {exc.colno}"))
            )
    return records


def _as_object(item: Any) -> dict[str, Any] | Exception:
    if isinstance(item, dict):
        return item
    return GenomeError(f"expected a JSON object, got {type(item).__name__}")


def genome_of(record: dict[str, Any] | Exception) -> Genome:
    """The genome a record carries; raises the record's own error if it is one."""
    if isinstance(record, Exception):
        raise record
    return Genome.from_dict(record)


def error_record(line: int, error: Exception) -> dict[str, Any]:
    return {"line": line, "error": str(error)}


# json.dumps's own output; records are trees of plain values, so the encoder need not
# keep every container's id to detect cycles (a tenth of a developed network's line)
_ENCODE = json.JSONEncoder(check_circular=False).encode


def write_jsonl_line(fh: TextIO, record: dict[str, Any]) -> None:
    fh.write(_ENCODE(record) + "\n")
