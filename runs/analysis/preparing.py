"""Preparing sweeps for the statistics: the prepared frame (:func:`prepare`), the lean
reader of a sweep directory (:func:`load_sweep`), the condition label, and the grouping
and tie-breaking helpers every statistic uses. The definitions are in the
:mod:`runs.analysis` package doc."""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
import pyarrow as pa

from ...envs.tasks import STRATA

# columns of a prepared frame (see prepare)
PREPARED = (
    "row",
    "network_id",
    "source",
    "stratum",
    "condition",
    "variant",
    "switch_step",
    "protocol",
    "eta",
    "decay",
    "n_episodes",
    "reward",
    "baseline",
    "gain",
    "gain_odd",
    "gain_even",
    "dw1_sum",
    "dw2_sum",
    "n_phase2",
)
GROUP = ["condition", "stratum"]  # one per-stratum table row per group
UNIT = ["condition", "network_id"]  # one network
_REQUIRED = ("network_id", "stratum", "eta", "decay", "rewards", "baseline_rewards")


# --------------------------------------------------------------------------- preparing


def _matrix(values: Any) -> np.ndarray:
    """An (n_rows, n_episodes) float array from a column of equal-length list cells (a
    pandas Series / array of arrays or lists, or a pyarrow list array); ragged or null
    cells are padded with NaN."""
    if isinstance(values, pa.ChunkedArray | pa.Array):
        arr = values.combine_chunks() if isinstance(values, pa.ChunkedArray) else values
        if len(arr) == 0:
            return np.empty((0, 0))
        if arr.null_count == 0:
            offsets = arr.offsets.to_numpy()
            width = offsets[1] - offsets[0]
            if np.all(np.diff(offsets) == width):
                flat = arr.values.slice(offsets[0], offsets[-1] - offsets[0])
                flat = flat.to_numpy(zero_copy_only=False).astype(np.float64)
                return flat.reshape(len(arr), int(width))
        values = np.asarray(arr.to_pylist(), dtype=object)
    vals = values.to_numpy() if hasattr(values, "to_numpy") else np.asarray(values, object)
    if len(vals) == 0:
        return np.empty((0, 0))
    try:
        out = np.stack(vals).astype(np.float64)
        if out.ndim == 2:
            return out
    except (ValueError, TypeError):
        pass
    lens = np.array([0 if v is None else len(v) for v in vals])
    out = np.full((len(vals), int(lens.max(initial=0))), np.nan)
    for i, v in enumerate(vals):  # only for ragged / null cells
        if lens[i]:
            out[i, : lens[i]] = [np.nan if x is None else float(x) for x in v]
    return out


class _Source:
    """Uniform column access to a pandas sweep frame or a pyarrow Table."""

    def __init__(self, sweep: pd.DataFrame | pa.Table):
        self.sweep = sweep
        self.arrow = isinstance(sweep, pa.Table)
        self.columns = list(sweep.column_names if self.arrow else sweep.columns)
        self.n = sweep.num_rows if self.arrow else len(sweep)

    def __contains__(self, name: str) -> bool:
        return name in self.columns

    def scalars(self, name: str) -> np.ndarray:
        col = self.sweep.column(name).to_pandas() if self.arrow else self.sweep[name]
        return col.to_numpy()

    def categorical(self, name: str, fill: str | None = None) -> pd.Categorical:
        """A string column as a categorical; nulls (and "") become ``fill`` if given."""
        if name not in self:
            cat = pd.Categorical(np.full(self.n, fill, dtype=object))
        elif self.arrow:
            enc = self.sweep.column(name).combine_chunks().dictionary_encode()
            codes = enc.indices.fill_null(-1).to_numpy(zero_copy_only=False)
            cats = [str(c) for c in enc.dictionary.to_pylist()]
            cat = pd.Categorical.from_codes(codes.astype(np.int64), categories=cats)
        else:
            col = self.sweep[name]
            cat = col.array if isinstance(col.dtype, pd.CategoricalDtype) else pd.Categorical(col)
        if fill is not None:
            if "" in cat.categories:
                cat = cat.remove_categories([""])
            if fill not in cat.categories:
                cat = cat.add_categories([fill])
            cat = cat.fillna(fill)
        return cat

    def lists(self, name: str, sl: slice) -> np.ndarray:
        if self.arrow:
            return _matrix(self.sweep.column(name).slice(sl.start, sl.stop - sl.start))
        return _matrix(self.sweep[name].iloc[sl])


def _mean(a: np.ndarray) -> np.ndarray:
    if a.shape[1] == 0:
        return np.full(a.shape[0], np.nan)
    return a.mean(axis=1)


def _strata_categorical(values: Any) -> pd.Categorical:
    """Strata as an ordered categorical in spec order (unknown labels after, sorted)."""
    values = values if isinstance(values, pd.Series) else pd.Series(values)
    if isinstance(values.dtype, pd.CategoricalDtype):
        present = values.cat.categories[np.unique(values.cat.codes[values.cat.codes >= 0])]
    else:
        present = pd.unique(values.dropna())
    extra = sorted({str(v) for v in present} - set(STRATA))
    return pd.Categorical(values, categories=[*STRATA, *extra], ordered=True)


def condition_label(variant: Any, switch_step: Any, protocol: Any) -> str:
    """``static`` or ``<variant>_s<switch>`` plus ``_off_on`` for the OFF->ON protocol."""
    missing = variant is None or (isinstance(variant, float) and math.isnan(variant))
    label = "static" if missing or variant in ("", "none") else str(variant)
    if switch_step is not None and not pd.isna(switch_step):
        label += f"_s{int(switch_step)}"
    if protocol == "off_on":
        label += "_off_on"
    return label


def is_prepared(frame: pd.DataFrame) -> bool:
    return all(c in frame.columns for c in PREPARED)


def prepare(sweep: pd.DataFrame | pa.Table, chunk_rows: int = 200_000) -> pd.DataFrame:
    """Reduce a sweep frame (or a pyarrow Table of the same layout, the lean path: see
    :func:`load_sweep`) to one row of scalars per input row; a prepared frame is returned
    as is.

    Columns: ``row`` (position in ``sweep``), ``network_id``, ``source``, ``stratum``
    (ordered categorical), ``condition`` (see the package doc), ``variant`` (``"none"`` when
    null), ``switch_step`` (float, NaN when null), ``protocol`` (``"always"`` when null),
    ``eta``, ``decay``, ``n_episodes``, ``reward`` = mean(rewards), ``baseline`` =
    mean(baseline_rewards), ``gain`` = reward - baseline, ``gain_odd`` / ``gain_even`` (the
    gain on the odd-numbered episodes, indices 0, 2, ..., and on the even-numbered ones,
    indices 1, 3, ...), ``dw1_sum`` / ``dw2_sum`` / ``n_phase2`` (sums of phase-1 / phase-2
    ``mean_abs_dw`` over, and the number of, the episodes that reached phase 2, i.e.
    length >= switch step; 0 when the columns or the switch step are absent). Rows with a
    non-finite gain are dropped. The lists are converted ``chunk_rows`` rows at a time.
    """
    if isinstance(sweep, pd.DataFrame) and is_prepared(sweep):
        return sweep
    src = _Source(sweep)
    missing = [c for c in _REQUIRED if c not in src]
    if missing:
        raise ValueError(f"sweep frame lacks column(s) {missing}")
    n = src.n
    reward, baseline, g_odd, g_even = (np.full(n, np.nan) for _ in range(4))
    n_ep = np.zeros(n, dtype=np.int64)
    dw1, dw2, n2 = np.zeros(n), np.zeros(n), np.zeros(n, dtype=np.int64)
    switch = (
        pd.to_numeric(pd.Series(src.scalars("switch_step")), errors="coerce").to_numpy(np.float64)
        if "switch_step" in src
        else np.full(n, np.nan)
    )
    has_dw = (
        all(c in src for c in ("lengths", "phase1_mean_abs_dw", "phase2_mean_abs_dw"))
        and np.isfinite(switch).any()
    )
    for start in range(0, n, chunk_rows):
        sl = slice(start, min(n, start + chunk_rows))
        r = src.lists("rewards", sl)
        b = src.lists("baseline_rewards", sl)
        if r.shape != b.shape:
            raise ValueError(
                f"rewards {r.shape} and baseline_rewards {b.shape} differ: "
                "the baseline must be on the same seeds"
            )
        n_ep[sl] = r.shape[1]
        reward[sl], baseline[sl] = _mean(r), _mean(b)
        g_odd[sl] = _mean(r[:, 0::2]) - _mean(b[:, 0::2])
        g_even[sl] = _mean(r[:, 1::2]) - _mean(b[:, 1::2])
        if has_dw and np.isfinite(switch[sl]).any():
            lengths = src.lists("lengths", sl)
            p1 = src.lists("phase1_mean_abs_dw", sl)
            p2 = src.lists("phase2_mean_abs_dw", sl)
            if lengths.shape == p1.shape == p2.shape == r.shape:  # else: not recorded
                reached = lengths >= switch[sl, None]  # NaN switch: False
                dw1[sl] = np.where(reached, np.nan_to_num(p1), 0.0).sum(axis=1)
                dw2[sl] = np.where(reached, np.nan_to_num(p2), 0.0).sum(axis=1)
                n2[sl] = reached.sum(axis=1)

    out = pd.DataFrame({
        "row": np.arange(n),
        "network_id": src.scalars("network_id"),
        "source": src.categorical("source"),
        "stratum": _strata_categorical(src.categorical("stratum")),
        "variant": src.categorical("variant", "none"),
        "switch_step": switch,
        "protocol": src.categorical("protocol", "always"),
        "eta": np.asarray(src.scalars("eta"), dtype=np.float64),
        "decay": np.asarray(src.scalars("decay"), dtype=np.float64),
        "n_episodes": n_ep,
        "reward": reward,
        "baseline": baseline,
        "gain": reward - baseline,
        "gain_odd": g_odd,
        "gain_even": g_even,
        "dw1_sum": dw1,
        "dw2_sum": dw2,
        "n_phase2": n2,
    })  # fmt: skip
    keys = ["variant", "switch_step", "protocol"]
    grouped = out.groupby(keys, dropna=False, sort=False, observed=True)  # by first row
    first = grouped.head(1)[keys]
    labels = np.array([condition_label(*k) for k in first.itertuples(index=False)], object)
    out["condition"] = pd.Categorical(labels[grouped.ngroup().to_numpy()])
    out = out[np.isfinite(out["gain"].to_numpy())]
    return out[list(PREPARED)].reset_index(drop=True)


# the columns the analysis reads (everything else in SWEEP_SCHEMA is left on disk): every
# sweep's, then those only a sweep with a physics switch needs (and baseline lengths, which
# only the raw frame carries)
_EVERY_SWEEP = (
    "network_id",
    "source",
    "stratum",
    "variant",
    "switch_step",
    "protocol",
    "eta",
    "decay",
    "rewards",
    "baseline_rewards",
)
_SWITCH_ONLY = ("lengths", "phase1_mean_abs_dw", "phase2_mean_abs_dw")
SWEEP_COLUMNS = (*_EVERY_SWEEP, *_SWITCH_ONLY, "baseline_lengths")


def load_sweep(path: str | Path, raw: bool = False, batch_rows: int = 200_000) -> pd.DataFrame:
    """Read a sweep directory (or file) for the analysis.

    By default the result is the prepared frame, built through pyarrow ``batch_rows`` rows
    at a time without per-cell Python objects (a 3.75M-row sweep needs a few hundred MB,
    where ``pandas.read_parquet`` of it needs > 10 GB); the weight-change columns are read
    only when the sweep has switch steps. ``raw=True`` gives the pandas frame of
    :data:`SWEEP_COLUMNS` instead (what :func:`unsolved_fraction` needs).
    """
    import pyarrow.compute as pc
    import pyarrow.dataset as ds

    dataset = ds.dataset(str(path), format="parquet")
    names = dataset.schema.names
    if raw:
        return dataset.to_table(columns=[c for c in SWEEP_COLUMNS if c in names]).to_pandas()
    cols = [c for c in _EVERY_SWEEP if c in names]
    if "switch_step" in names:
        switch = dataset.to_table(columns=["switch_step"]).column("switch_step")
        if pc.any(pc.is_valid(switch)).as_py():
            cols += [c for c in _SWITCH_ONLY if c in names]
    parts, offset = [], 0
    for batch in dataset.to_batches(
        columns=cols, batch_size=batch_rows, batch_readahead=2, fragment_readahead=1
    ):
        if batch.num_rows == 0:
            continue
        part = prepare(pa.Table.from_batches([batch]))
        part["row"] += offset
        offset += batch.num_rows
        parts.append(part)
    if not parts:
        return prepare(dataset.to_table(columns=cols))
    for c in ("source", "variant", "protocol", "condition", "stratum"):  # one category set
        cats = sorted({str(x) for p in parts for x in p[c].cat.categories})
        if c == "stratum":
            cats = [*STRATA, *sorted(set(cats) - set(STRATA))]
        for p in parts:
            p[c] = p[c].cat.set_categories(cats, ordered=c == "stratum")
    return pd.concat(parts, ignore_index=True)


def _first_max(frame: pd.DataFrame, keys: list[str], value: str) -> pd.DataFrame:
    """The row of each ``keys`` group with the largest ``value``; ties: grid order
    (eta, then decay, ascending). NaN values lose; a group of NaNs only is left out."""
    if frame.empty:
        return frame.iloc[:0].reset_index(drop=True)
    grouped = frame.groupby(keys, observed=True, sort=False, dropna=False)
    gid = grouped.ngroup().to_numpy()
    v = frame[value].to_numpy(np.float64)
    top = grouped[value].transform("max").to_numpy(np.float64)
    cand = np.flatnonzero(v == top)  # the maxima (NaN == NaN is False)
    order = cand[
        np.lexsort((frame["decay"].to_numpy()[cand], frame["eta"].to_numpy()[cand], gid[cand]))
    ]
    g = gid[order]
    first = np.ones(len(order), dtype=bool)
    first[1:] = g[1:] != g[:-1]
    return frame.iloc[order[first]].reset_index(drop=True)


def _groups(frame: pd.DataFrame, keys: list[str] = GROUP):
    return frame.groupby(keys, observed=True, sort=True, dropna=False)


def _stratum_order(table: pd.DataFrame, keys: list[str] = GROUP) -> pd.DataFrame:
    if "stratum" in table.columns:
        table = table.assign(stratum=_strata_categorical(table["stratum"]))
    return table.sort_values(keys, kind="stable").reset_index(drop=True)
