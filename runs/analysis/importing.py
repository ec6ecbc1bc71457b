"""Published sweeps (the authors' MorphoNAS-PL files) read into the project's sweep dataset.

``morphoplast sweep import=FILE`` (:func:`import_sweep`) writes a sweep directory (Parquet
parts plus ``_manifest.json``, as ``morphoplast sweep`` does) that :func:`load_sweep` and
``morphoplast analyze`` read like any other sweep. The published files hold one row per
(network, grid point) with the per-row MEANS over the 20 episodes (seeds 42..61), not the
per-episode lists of :data:`runs.schema.SWEEP_SCHEMA`; so the imported dataset has its own
layout, :data:`MEANS_SCHEMA`, and the statistics that need per-episode lists (split-half
cross-validation, the unsolved-fraction curves, the phase-2 / phase-1 weight-change ratio
over episodes that reached the switch) report that they are unavailable.

Formats (recognised by their columns; :func:`read_published`):

* ``nonstationary_parquet``: the non-stationary sweeps (``experiments/B0.6/sweep/
  B0_6_<variant>.parquet``, the golden ``B0_6_heavy_pole.parquet``): ``network_id``,
  ``stratum``, ``eta``, ``decay``, ``variant``, ``switch_step``, ``num_neurons``,
  ``num_connections``, ``{baseline,plastic}_{total,phase1,phase2}_reward``,
  ``delta_reward_{total,phase1,phase2}``, ``phase{1,2}_mean_abs_dw``, ...;
* ``static_parquet``: a static sweep with ``baseline_avg_reward``, ``plastic_avg_reward``
  and ``delta_reward`` (the B0.5+ layout);
* ``random_rnn_jsonl``: the random-RNN sweep (``experiments/B2/sweep/random_rnn_sweep.jsonl``
  or a directory of its ``chunk_<k>.jsonl`` files, read in ascending k): one JSON object a
  line with ``source_network_id``, ``random_seed``, ``num_neurons``, ``num_connections``,
  ``eta``, ``decay``, ``baseline_reward``, ``plastic_reward``, ``delta_reward``,
  ``mean_abs_delta_per_step``. A network is a (source_network_id, random_seed) pair; its
  ``network_id`` here is its index in order of first appearance. It has no stratum column:
  the stratum is that of the network's baseline reward (seeds 42..61), as the authors
  did (STATISTICS.md 13).

The published deltas are copied, not recomputed (plastic - baseline can differ from them
in the last bit, which would move argmax ties), and the rows keep the file's order, which
breaks every per-network tie (STATISTICS.md 0).
"""

from __future__ import annotations

import gzip
import hashlib
import json
import re
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
import pyarrow as pa

from ...envs.tasks import task_spec

MEANS_SCHEMA = pa.schema([
    ("network_id", pa.int64()),
    ("source", pa.string()),  # "morphonas" or "random"
    ("stratum", pa.string()),
    ("n_neurons", pa.int64()),
    ("n_edges", pa.int64()),
    ("variant", pa.string()),  # null: static
    ("switch_step", pa.int64()),  # null: static
    ("protocol", pa.string()),  # "always" | "off_on"
    ("eta", pa.float64()),
    ("decay", pa.float64()),
    ("n_episodes", pa.int64()),  # episodes behind each mean (20 in the published sweeps)
    ("reward", pa.float64()),  # mean plastic reward (whole episode)
    ("baseline", pa.float64()),  # mean frozen reward, same seeds and physics
    ("gain", pa.float64()),  # the published delta (whole episode)
    ("baseline_phase1", pa.float64()),
    ("baseline_phase2", pa.float64()),
    ("gain_phase1", pa.float64()),
    ("gain_phase2", pa.float64()),
    ("dw_phase1", pa.float64()),  # mean over episodes of the phase's per-step mean |dw|
    ("dw_phase2", pa.float64()),
    ("mean_abs_dw", pa.float64()),
    ("source_network", pa.int64()),  # random RNN: the network it is matched to
    ("graph_seed", pa.int64()),  # random RNN: the graph's sampling seed
    ("source_row", pa.int64()),  # the row's position in the published file(s)
])  # fmt: skip

FORMATS = ("nonstationary_parquet", "static_parquet", "random_rnn_jsonl")
PUBLISHED_EPISODES = 20  # every published sweep: seeds 42..61


def _natural_key(path: Path) -> list:
    return [int(t) if t.isdigit() else t for t in re.split(r"(\d+)", path.name)]


def _files(path: Path) -> list[Path]:
    if path.is_dir():
        found = [
            p
            for p in path.iterdir()
            if p.name.endswith((".parquet", ".jsonl", ".jsonl.gz")) and not p.name.startswith(".")
        ]
        if not found:
            raise ValueError(f"{path} holds no .parquet or .jsonl files to import")
        return sorted(found, key=_natural_key)
    if not path.is_file():
        raise FileNotFoundError(f"no published sweep file {path}")
    return [path]


def _read_jsonl(paths: list[Path]) -> pd.DataFrame:
    records = []
    for p in paths:
        opener = gzip.open if p.name.endswith(".gz") else open
        with opener(p, "rt") as fh:
            for number, line in enumerate(fh, 1):
                if line.strip():
                    try:
                        records.append(json.loads(line))
                    except json.JSONDecodeError as exc:
                        raise ValueError(f"{p} line {number}: not JSON ({exc.msg})") from None
    return pd.DataFrame.from_records(records)


def detect_format(columns: Any) -> str:
    """The published layout a set of column names belongs to (see the module doc)."""
    cols = set(columns)
    if {"delta_reward_phase2", "delta_reward_total", "baseline_phase2_reward"} <= cols:
        return "nonstationary_parquet"
    if {"source_network_id", "random_seed", "delta_reward", "baseline_reward"} <= cols:
        return "random_rnn_jsonl"
    if {"delta_reward", "baseline_avg_reward", "plastic_avg_reward"} <= cols:
        return "static_parquet"
    raise ValueError(
        "not a published sweep layout: expected the non-stationary parquet columns "
        "(delta_reward_total, delta_reward_phase2, ...), the static ones (delta_reward, "
        "baseline_avg_reward, plastic_avg_reward) or the random-RNN JSON Lines fields "
        f"(source_network_id, random_seed, delta_reward, ...); got {sorted(cols)[:12]}"
    )


def _col(df: pd.DataFrame, name: str, default: Any = np.nan) -> pd.Series:
    if name in df.columns:
        return df[name]
    return pd.Series([default] * len(df), index=df.index, dtype=object if default is None else None)


def _int_col(df: pd.DataFrame, name: str) -> pd.Series:
    if name not in df.columns:
        return pd.Series(pd.array([pd.NA] * len(df), dtype="Int64"), index=df.index)
    return pd.to_numeric(df[name], errors="coerce").astype("Int64")


def read_published(
    path: str | Path,
    task: str = "cartpole",
    variant: str | None = None,
    protocol: str | None = None,
) -> tuple[pd.DataFrame, str]:
    """The rows of a published sweep file (or directory of files) in :data:`MEANS_SCHEMA`
    columns, in file order, and the format's name. ``variant`` / ``protocol`` fill the
    columns a file lacks (the published OFF->ON files carry no protocol column:
    ``protocol="off_on"``); ``task`` gives the strata of the random-RNN networks."""
    files = _files(Path(path))
    jsonl = [p for p in files if p.name.endswith((".jsonl", ".jsonl.gz"))]
    if jsonl and len(jsonl) != len(files):
        raise ValueError(f"{path} mixes JSON Lines and Parquet files")
    df = (
        _read_jsonl(files)
        if jsonl
        else pd.concat([pd.read_parquet(p) for p in files], ignore_index=True)
    )
    fmt = detect_format(df.columns)
    n = len(df)
    out = pd.DataFrame(index=df.index)
    if fmt == "random_rnn_jsonl":
        key = list(zip(df["source_network_id"], df["random_seed"], strict=True))
        codes, _ = pd.factorize(pd.Series(key, dtype=object), sort=False)
        out["network_id"] = codes.astype(np.int64)
        out["source"] = "random"
        spec = task_spec(task)
        first_baseline = df.groupby(codes, sort=False)["baseline_reward"].transform("first")
        out["stratum"] = [spec.stratum(float(b)) for b in first_baseline]
        out["reward"] = df["plastic_reward"].astype(float)
        out["baseline"] = df["baseline_reward"].astype(float)
        out["gain"] = df["delta_reward"].astype(float)
        out["mean_abs_dw"] = _col(df, "mean_abs_delta_per_step").astype(float)
        out["source_network"] = _int_col(df, "source_network_id")
        out["graph_seed"] = _int_col(df, "random_seed")
        for c in ("baseline_phase1", "baseline_phase2", "gain_phase1", "gain_phase2"):
            out[c] = np.nan
        out["dw_phase1"] = out["dw_phase2"] = np.nan
    else:
        out["network_id"] = df["network_id"].astype(np.int64)
        out["source"] = _col(df, "source", "morphonas").fillna("morphonas").astype(str)
        out["stratum"] = df["stratum"].astype(str)
        if fmt == "nonstationary_parquet":
            out["reward"] = df["plastic_total_reward"].astype(float)
            out["baseline"] = df["baseline_total_reward"].astype(float)
            out["gain"] = df["delta_reward_total"].astype(float)
            out["baseline_phase1"] = df["baseline_phase1_reward"].astype(float)
            out["baseline_phase2"] = df["baseline_phase2_reward"].astype(float)
            out["gain_phase1"] = df["delta_reward_phase1"].astype(float)
            out["gain_phase2"] = df["delta_reward_phase2"].astype(float)
            out["dw_phase1"] = _col(df, "phase1_mean_abs_dw").astype(float)
            out["dw_phase2"] = _col(df, "phase2_mean_abs_dw").astype(float)
            out["mean_abs_dw"] = np.nan
        else:
            out["reward"] = df["plastic_avg_reward"].astype(float)
            out["baseline"] = df["baseline_avg_reward"].astype(float)
            out["gain"] = df["delta_reward"].astype(float)
            for c in ("baseline_phase1", "baseline_phase2", "gain_phase1", "gain_phase2"):
                out[c] = np.nan
            out["dw_phase1"] = out["dw_phase2"] = np.nan
            out["mean_abs_dw"] = _col(df, "mean_abs_delta_per_step").astype(float)
        out["source_network"] = out["network_id"]
        out["graph_seed"] = pd.array([pd.NA] * n, dtype="Int64")
    out["n_neurons"] = _int_col(df, "num_neurons")
    out["n_edges"] = _int_col(df, "num_connections")
    if "variant" in df.columns:
        out["variant"] = df["variant"].where(df["variant"].notna(), None)
    else:
        out["variant"] = variant
    out["switch_step"] = _int_col(df, "switch_step")
    if "protocol" in df.columns:
        out["protocol"] = df["protocol"].fillna(protocol or "always").astype(str)
    else:
        out["protocol"] = protocol or "always"
    out["eta"] = df["eta"].astype(float)
    out["decay"] = df["decay"].astype(float)
    out["n_episodes"] = PUBLISHED_EPISODES
    out["source_row"] = np.arange(n, dtype=np.int64)
    if out["variant"].isna().all() and out["switch_step"].notna().any():
        raise ValueError(f"{path}: rows have a switch step but no variant; give variant=...")
    return out[[f.name for f in MEANS_SCHEMA]].reset_index(drop=True), fmt


def _sha256(paths: list[Path]) -> str:
    h = hashlib.sha256()
    for p in paths:
        with open(p, "rb") as fh:
            for block in iter(lambda: fh.read(1 << 20), b""):
                h.update(block)
    return h.hexdigest()


def import_sweep(
    path: str | Path,
    out: str | Path,
    name: str,
    task: str = "cartpole",
    seeds: list[int] | None = None,
    variant: str | None = None,
    protocol: str | None = None,
    chunk_rows: int = 100_000,
) -> dict[str, Any]:
    """Write the published sweep at ``path`` as the sweep dataset ``out`` (parts in file
    order plus a manifest with ``kind: sweep``, ``imported`` and ``per_episode: false``);
    rerunning on the same file keeps it, another file into the same ``out`` is refused.
    Returns the manifest settings."""
    from ..parts import PartWriter

    files = _files(Path(path))
    rows, fmt = read_published(path, task, variant, protocol)
    if rows.empty:
        raise ValueError(f"{path} holds no rows")
    switch = sorted({int(s) for s in rows["switch_step"].dropna()})
    variants = sorted({str(v) for v in rows["variant"].dropna()})
    settings = {
        "kind": "sweep",
        "name": name,
        "task": task_spec(task).name,
        "imported": {
            "path": str(Path(path).resolve()),
            "files": [p.name for p in files],
            "sha256": _sha256(files),
            "format": fmt,
        },
        "per_episode": False,
        "etas": sorted(set(rows["eta"].tolist())),
        "decays": sorted(set(rows["decay"].tolist())),
        "seeds": list(seeds) if seeds is not None else list(range(42, 62)),
        "variant": variants[0] if len(variants) == 1 else variants or None,
        "switch_steps": switch or [None],
        "protocol": sorted(set(rows["protocol"])),
    }
    writer = PartWriter(Path(out), MEANS_SCHEMA, settings).open()
    for k, start in enumerate(range(0, len(rows), chunk_rows)):
        if writer.done(k):
            continue
        part = rows.iloc[start : start + chunk_rows]
        table = pa.Table.from_pandas(part, schema=MEANS_SCHEMA, preserve_index=False)
        writer.write(k, table.to_pylist())
    writer.finish(networks=int(rows["network_id"].nunique()), rows=len(rows), format=fmt)
    return settings
