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
    "baseline_phase1",
    "baseline_phase2",
    "gain_phase1",
    "gain_phase2",
    "dw_phase1",
    "dw_phase2",
    "per_episode",
)
GROUP = ["condition", "stratum"]  # one per-stratum table row per group
UNIT = ["condition", "network_id"]  # one network
_REQUIRED = ("network_id", "stratum", "eta", "decay", "rewards", "baseline_rewards")
# an imported published sweep (runs.analysis.importing.MEANS_SCHEMA): per-row means only
_REQUIRED_MEANS = ("network_id", "stratum", "eta", "decay", "reward", "baseline", "gain")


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


def _scalar_column(src: _Source, name: str) -> np.ndarray:
    if name not in src:
        return np.full(src.n, np.nan)
    return pd.to_numeric(pd.Series(src.scalars(name)), errors="coerce").to_numpy(np.float64)


def prepare(sweep: pd.DataFrame | pa.Table, chunk_rows: int = 200_000) -> pd.DataFrame:
    """Reduce a sweep frame (or a pyarrow Table of the same layout, the lean path: see
    :func:`load_sweep`) to one row of scalars per input row; a prepared frame is returned
    as is.

    Columns: ``row`` (position in ``sweep``: the file order, which breaks every per-network
    tie), ``network_id``, ``source``, ``stratum`` (ordered categorical), ``condition`` (see
    the package doc), ``variant`` (``"none"`` when null), ``switch_step`` (float, NaN when
    null), ``protocol`` (``"always"`` when null), ``eta``, ``decay``, ``n_episodes``,
    ``reward`` = mean(rewards), ``baseline`` = mean(baseline_rewards), ``gain`` = reward -
    baseline, ``gain_odd`` / ``gain_even`` (the gain on the odd-numbered episodes, indices
    0, 2, ..., and on the even-numbered ones, indices 1, 3, ...), ``dw1_sum`` / ``dw2_sum``
    / ``n_phase2`` (sums of phase-1 / phase-2 ``mean_abs_dw`` over, and the number of, the
    episodes that reached phase 2, i.e. length >= switch step; 0 when the columns or the
    switch step are absent), the phase means ``baseline_phase1`` / ``baseline_phase2``
    (frozen network), ``gain_phase1`` / ``gain_phase2`` (plastic - frozen reward earned
    before / from the switch step) and ``dw_phase1`` / ``dw_phase2`` (mean over episodes of
    the per-step mean |dw| in the phase; NaN where not recorded), and ``per_episode``
    (False for an imported published sweep, which holds per-row means only: then
    ``gain_odd`` / ``gain_even`` are NaN and the split-half statistics are unavailable).
    Rows with a non-finite gain are dropped. The lists are converted ``chunk_rows`` rows at
    a time.
    """
    if isinstance(sweep, pd.DataFrame) and is_prepared(sweep):
        return sweep
    src = _Source(sweep)
    means = "rewards" not in src and all(c in src for c in _REQUIRED_MEANS)
    required = _REQUIRED_MEANS if means else _REQUIRED
    missing = [c for c in required if c not in src]
    if missing:
        raise ValueError(f"sweep frame lacks column(s) {missing}")
    n = src.n
    switch = _scalar_column(src, "switch_step")
    dw1, dw2, n2 = np.zeros(n), np.zeros(n), np.zeros(n, dtype=np.int64)
    if means:
        reward, baseline = _scalar_column(src, "reward"), _scalar_column(src, "baseline")
        gain = _scalar_column(src, "gain")
        g_odd, g_even = np.full(n, np.nan), np.full(n, np.nan)
        n_ep = _scalar_column(src, "n_episodes") if "n_episodes" in src else np.full(n, np.nan)
        n_ep = np.nan_to_num(n_ep, nan=0).astype(np.int64)
        b1, b2 = _scalar_column(src, "baseline_phase1"), _scalar_column(src, "baseline_phase2")
        gp1, gp2 = _scalar_column(src, "gain_phase1"), _scalar_column(src, "gain_phase2")
        m1, m2 = _scalar_column(src, "dw_phase1"), _scalar_column(src, "dw_phase2")
    else:
        reward, baseline, g_odd, g_even, b1, b2, gp1, gp2, m1, m2 = (
            np.full(n, np.nan) for _ in range(10)
        )
        n_ep = np.zeros(n, dtype=np.int64)
        has_dw = (
            all(c in src for c in ("lengths", "phase1_mean_abs_dw", "phase2_mean_abs_dw"))
            and np.isfinite(switch).any()
        )
        has_phases = all(
            c in src for c in ("phase1_rewards", "phase2_rewards", "baseline_phase1_rewards")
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
            if has_phases:
                p1, p2 = src.lists("phase1_rewards", sl), src.lists("phase2_rewards", sl)
                bp1 = src.lists("baseline_phase1_rewards", sl)
                if p1.shape == p2.shape == bp1.shape == r.shape:  # else: not recorded
                    b1[sl], b2[sl] = _mean(bp1), _mean(b - bp1)
                    gp1[sl], gp2[sl] = _mean(p1) - b1[sl], _mean(p2) - b2[sl]
            if has_dw and np.isfinite(switch[sl]).any():
                lengths = src.lists("lengths", sl)
                p1 = src.lists("phase1_mean_abs_dw", sl)
                p2 = src.lists("phase2_mean_abs_dw", sl)
                if lengths.shape == p1.shape == p2.shape == r.shape:  # else: not recorded
                    m1[sl], m2[sl] = _mean(p1), _mean(p2)
                    reached = lengths >= switch[sl, None]  # NaN switch: False
                    dw1[sl] = np.where(reached, np.nan_to_num(p1), 0.0).sum(axis=1)
                    dw2[sl] = np.where(reached, np.nan_to_num(p2), 0.0).sum(axis=1)
                    n2[sl] = reached.sum(axis=1)
        gain = reward - baseline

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
        "gain": gain,
        "gain_odd": g_odd,
        "gain_even": g_even,
        "dw1_sum": dw1,
        "dw2_sum": dw2,
        "n_phase2": n2,
        "baseline_phase1": b1,
        "baseline_phase2": b2,
        "gain_phase1": gp1,
        "gain_phase2": gp2,
        "dw_phase1": m1,
        "dw_phase2": m2,
        "per_episode": np.full(n, not means),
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
_SWITCH_ONLY = (
    "lengths",
    "phase1_mean_abs_dw",
    "phase2_mean_abs_dw",
    "phase1_rewards",
    "phase2_rewards",
    "baseline_phase1_rewards",
)
SWEEP_COLUMNS = (*_EVERY_SWEEP, *_SWITCH_ONLY, "baseline_lengths")
# the columns of an imported published sweep (per-row means; runs.analysis.importing)
MEANS_COLUMNS = (
    *_EVERY_SWEEP[:8],
    "n_episodes",
    "reward",
    "baseline",
    "gain",
    "baseline_phase1",
    "baseline_phase2",
    "gain_phase1",
    "gain_phase2",
    "dw_phase1",
    "dw_phase2",
)


def load_sweep(path: str | Path, raw: bool = False, batch_rows: int = 200_000) -> pd.DataFrame:
    """Read a sweep directory (or file) for the analysis.

    By default the result is the prepared frame, built through pyarrow ``batch_rows`` rows
    at a time without per-cell Python objects (a 3.75M-row sweep needs a few hundred MB,
    where ``pandas.read_parquet`` of it needs > 10 GB); the weight-change columns are read
    only when the sweep has switch steps. ``raw=True`` gives the pandas frame of
    :data:`SWEEP_COLUMNS` instead (what :func:`unsolved_fraction` needs). An imported
    published sweep (per-row means, :data:`MEANS_COLUMNS`) is read whole: it has no lists.
    """
    import pyarrow.compute as pc
    import pyarrow.dataset as ds

    dataset = ds.dataset(str(path), format="parquet")
    names = dataset.schema.names
    if "rewards" not in names and "reward" in names:  # imported: means only
        table = dataset.to_table(columns=[c for c in MEANS_COLUMNS if c in names])
        return table.to_pandas() if raw else prepare(table)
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
    """The row of each ``keys`` group with the largest ``value``; ties: the first such row
    in ``frame``'s order (pandas ``idxmax``, the published rule: for a prepared frame that
    is the sweep file's order, for a per-point table sorted by (eta, decay) it is the
    ascending grid order). NaN values lose; a group of NaNs only is left out."""
    if frame.empty:
        return frame.iloc[:0].reset_index(drop=True)
    grouped = frame.groupby(keys, observed=True, sort=False, dropna=False)
    gid = grouped.ngroup().to_numpy()
    v = frame[value].to_numpy(np.float64)
    top = grouped[value].transform("max").to_numpy(np.float64)
    cand = np.flatnonzero(v == top)  # the maxima (NaN == NaN is False), in frame order
    order = cand[np.argsort(gid[cand], kind="stable")]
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
