"""Statistics of plasticity sweeps, per baseline stratum (spec section 6, paper sections 4-5).

Every function here is pure: it takes DataFrames and returns DataFrames (or plain values);
only :func:`analyze`, the driver, writes files. A *sweep frame* is what
``pandas.read_parquet(sweep_dir)`` returns for the layout of :data:`runs.schema.SWEEP_SCHEMA`:
one row per (network, switch step, grid point), per-episode lists over the sweep's seeds,
and in every row the frozen network's episodes on the same seeds and physics
(``baseline_*``). List cells may be numpy arrays or Python lists.

Work flow and memory
--------------------
The per-episode lists are reduced once, by :func:`prepare`, to one small row of scalars
per input row (mean plastic reward, mean baseline reward, the gain, the gains on the odd-
and even-numbered episodes, weight-change sums). Every statistic takes either a raw sweep
frame or a prepared one (a raw frame is prepared on the fly), so a caller that computes
several statistics prepares once and passes the prepared frame. Per-network results
(:func:`network_table`) are computed once as well and can be passed in through the
``networks=`` arguments. Only :func:`unsolved_fraction` goes back to the raw lists (the
episode lengths of each network's oracle row and its baseline).

``pandas.read_parquet`` of a full 3.75M-row sweep materialises one Python object per list
cell (> 10 GB). :func:`load_sweep` reads a sweep directory through pyarrow in batches
straight into the prepared frame (about 2 GB peak, seconds); the statistics are the same
(tested). On a synthetic 50,000-network x 75-point x 20-seed sweep: ``load_sweep`` ~6 s,
``analyze`` (every per-sweep statistic, 1000 bootstrap resamples, figures) ~8 s.

Definitions (where the paper leaves a choice, the choice is stated here)
------------------------------------------------------------------------
* **gain** of a row: ``mean(rewards) - mean(baseline_rewards)`` (the paper's delta-r).
  Rows whose gain is not finite (a network that was not evaluated) are dropped by
  :func:`prepare`.
* **condition**: the (variant, switch step, protocol) a row was run under, as a label
  (``static``; ``heavy_pole_s200``; ``gravity_2x_s200_off_on``; ...). Every per-stratum
  table is per (condition, stratum), so a sweep holding several variants or switch steps
  is analysed condition by condition. A *network* is a (condition, network_id) pair.
* **grid order**: points sorted by (eta, decay) ascending, which is the published
  eta-major order. Every arg-max ("best point") breaks ties by taking the first point in
  grid order.
* **oracle** of a network: its best grid point by gain (max over points, including the
  eta = 0 points if the grid has them, so the oracle gain is then >= 0). A network is
  *improved* when its oracle gain is > 0. The **oracle eta sign** fractions are over all
  networks of the stratum and, separately (``*_improved``), over the improved ones only,
  because a network whose every point ties at gain 0 gets the first grid point (the most
  negative eta) as its oracle by the tie rule.
* **best fixed point** of a stratum: the point with the highest mean gain over the
  stratum's networks (ties: grid order). ``best_fixed_plastic`` is False when it is an
  eta = 0 point. The report prints the best eta / lambda as "---" (the paper's Perfect
  row) when no fixed plastic setting helps the average network: the best point is an
  eta = 0 point or its mean gain is <= 0.
* **regret** = ``1 - fixed_gain / oracle_gain``. When the oracle mean gain is <= 0 (no
  benefit to lose) regret is defined as 1 (100%, the paper's Perfect / Acrobot
  convention). With an eta = 0 point in the grid the in-sample regret lies in [0, 1];
  otherwise (and for the cross-validated regret) it is not clipped.
* **split-half cross-validation**: episodes are numbered from 1; the *odd-numbered* ones
  (1st, 3rd, ..., list indices 0, 2, 4, ...) choose, the *even-numbered* ones (indices
  1, 3, 5, ...) score. ``cv_oracle_gain`` = mean over networks of the even-half gain at
  each network's odd-half best point; ``cv_fixed_gain`` = the even-half mean gain of the
  stratum's odd-half best fixed point; ``cv_regret`` = regret of the two (same edge rule).
  ``cv_advantage_share`` = ``(cv_oracle_gain - cv_fixed_gain) / (oracle_gain -
  best_fixed_gain)``: the share of the in-sample (all-episode) oracle advantage that
  survives cross-validation; NaN when the in-sample advantage is <= 0.
* **harm rate**: fraction of (network, plastic point) pairs (eta != 0) with gain < 0;
  ``harm_mean_normalised`` = mean gain / ``scale`` (500) over the harmed pairs.
* **Cohen's d** (anti-Hebbian minus Hebbian): over all (network, point) gains of the
  stratum with eta < 0 versus eta > 0, pooled-SD d (positive = anti-Hebbian better);
  NaN when the pooled SD is 0 or a group has < 2 values. 95% CI: percentile bootstrap
  over networks (a network's pairs move together), ``numpy.random.default_rng(seed)``
  per (condition, stratum), ``n_boot`` resamples; NaN for a stratum of one network.
  p: two-sided Mann-Whitney U of the two groups of gains.
* **Kruskal-Wallis**: gains of all (network, point) pairs of the stratum grouped by eta
  level, and separately by decay level (eta = 0 points included in both);
  epsilon^2 = H / (N - 1) with N the number of pairs; NaN when all gains are equal or
  there is only one level.
* **ceiling-corrected capture**: mean oracle gain / mean headroom, headroom = ``ceiling``
  - baseline mean reward (CartPole 500, Acrobot 0); NaN when the mean headroom is <= 0.
* **stratum transition rate**: fraction of networks whose mean reward at their oracle
  point is >= ``top_threshold`` (CartPole 475, Acrobot -100); ``frac_baseline_top`` is the
  same for the frozen network on the sweep's seeds.
* **adaptation premium** (per non-stationary condition): per network, its oracle gain in
  the non-stationary sweep minus its oracle gain in the static sweep, both restricted to
  the (network, eta, decay) points the two sweeps share, over networks in both; mean per
  stratum, two-sided Wilcoxon signed-rank p (NaN when every premium is 0).
* **weight-change ratio** (phase 2 / phase 1): over the stratum's plastic rows and the
  episodes that reached phase 2 (length >= switch step), mean ``phase2_mean_abs_dw`` /
  mean ``phase1_mean_abs_dw`` (a ratio of means).
* **OFF->ON retention**: per (variant, switch step), mean oracle gain under OFF->ON /
  mean oracle gain always-on, over the networks (and points) both sweeps contain; NaN when
  the always-on mean is <= 0. ``frac_improved_off_on``: oracle gain > 0 under OFF->ON.
* **dose-response**: for each (variant, protocol) with several switch steps, the mean
  oracle gain per (stratum, switch step) (the oracle is per network and switch step);
  Spearman rho of the mean gain against the switch step (``rho``, n = number of switch
  steps, as the paper's rho = 1.0) and, for reference, of every network's oracle gain
  against its switch step (``rho_networks``). rho against the post-switch duration
  (max_steps - switch step) is ``-rho``.
* **competence**: fraction of a pool's networks not in the weak stratum;
  ``ratio_vs_random`` = that fraction / the random pool's.
* **unsolved fraction** (Acrobot): an episode of length L < ``max_steps`` was solved at
  step L, one of length ``max_steps`` never; at step t (0..max_steps) the unsolved
  fraction is the share of episodes not solved at any step <= t. Curves for the baseline
  episodes and for each network's oracle point's episodes, pooled over the stratum.
"""

from __future__ import annotations

import math
import re
import warnings
from collections.abc import Iterable, Mapping
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
import pyarrow as pa
from scipy import stats

from ..envs.tasks import STRATA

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
    (ordered categorical), ``condition`` (see the module doc), ``variant`` (``"none"`` when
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


# the columns the analysis reads (everything else in SWEEP_SCHEMA is left on disk)
SWEEP_COLUMNS = (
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
    "lengths",
    "phase1_mean_abs_dw",
    "phase2_mean_abs_dw",
    "baseline_lengths",
)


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
    cols = [
        c
        for c in (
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
        if c in names
    ]
    if "switch_step" in names:
        switch = dataset.to_table(columns=["switch_step"]).column("switch_step")
        if pc.any(pc.is_valid(switch)).as_py():
            cols += [
                c for c in ("lengths", "phase1_mean_abs_dw", "phase2_mean_abs_dw") if c in names
            ]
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


# --------------------------------------------------------------------------- per network


def network_table(frame: pd.DataFrame) -> pd.DataFrame:
    """One row per network (condition, network_id): its oracle point and the split-half
    choice.

    Columns: ``condition``, ``network_id``, ``stratum``, ``source``, ``variant``,
    ``switch_step``, ``protocol``, ``n_points``, ``baseline`` (mean baseline reward),
    ``oracle_eta``, ``oracle_decay``, ``oracle_gain``, ``oracle_reward`` (mean plastic
    reward at the oracle point), ``oracle_row`` (its position in the raw sweep),
    ``cv_eta``, ``cv_decay`` (the best point on the odd-numbered episodes) and ``cv_gain``
    (the even-numbered episodes' gain there).
    """
    p = prepare(frame)
    best = _first_max(p, UNIT, "gain")
    out = best[
        [
            *UNIT,
            "stratum",
            "source",
            "variant",
            "switch_step",
            "protocol",
            "baseline",
            "eta",
            "decay",
            "gain",
            "reward",
            "row",
        ]
    ].rename(
        columns={
            "eta": "oracle_eta",
            "decay": "oracle_decay",
            "gain": "oracle_gain",
            "reward": "oracle_reward",
            "row": "oracle_row",
        }
    )
    cv = _first_max(p, UNIT, "gain_odd")[[*UNIT, "eta", "decay", "gain_even"]]
    cv = cv.rename(columns={"eta": "cv_eta", "decay": "cv_decay", "gain_even": "cv_gain"})
    n_points = p.groupby(UNIT, observed=True).size().rename("n_points").reset_index()
    out = out.merge(n_points, on=UNIT).merge(cv, on=UNIT, how="left")
    out.insert(len(UNIT) + 2, "n_points", out.pop("n_points"))
    return _stratum_order(out, [*GROUP, "network_id"])


def _networks(frame, networks):
    return network_table(frame) if networks is None else networks


# --------------------------------------------------------------------------- per stratum


def point_gains(frame: pd.DataFrame) -> pd.DataFrame:
    """Per (condition, stratum, eta, decay): ``n_networks``, ``mean_gain``, ``sd_gain``,
    ``mean_gain_odd``, ``mean_gain_even``, ``frac_harmed`` (gain < 0), ``frac_improved``
    (gain > 0) and ``plastic`` (eta != 0). The heatmap's cells and the fixed-point
    candidates."""
    p = prepare(frame)
    d = p.assign(harmed=p["gain"] < 0, improved=p["gain"] > 0)
    t = (
        _groups(d, [*GROUP, "eta", "decay"])
        .agg(
            n_networks=("gain", "size"),
            mean_gain=("gain", "mean"),
            sd_gain=("gain", "std"),
            mean_gain_odd=("gain_odd", "mean"),
            mean_gain_even=("gain_even", "mean"),
            frac_harmed=("harmed", "mean"),
            frac_improved=("improved", "mean"),
        )
        .reset_index()
    )
    t["plastic"] = t["eta"] != 0
    return _stratum_order(t, [*GROUP, "eta", "decay"])


def oracle_summary(frame: pd.DataFrame, networks: pd.DataFrame | None = None) -> pd.DataFrame:
    """Per (condition, stratum): ``n_networks``, ``baseline_mean``, ``oracle_gain`` (mean
    oracle gain), ``oracle_gain_sd``, ``frac_improved`` (oracle gain > 0), and the oracle
    eta sign fractions ``frac_oracle_eta_neg`` / ``_zero`` / ``_pos`` over all networks and
    ``frac_oracle_eta_neg_improved`` / ``_pos_improved`` over the improved networks."""
    n = _networks(frame, networks)
    d = n.assign(
        improved=n["oracle_gain"] > 0,
        neg=n["oracle_eta"] < 0,
        zero=n["oracle_eta"] == 0,
        pos=n["oracle_eta"] > 0,
    )
    d = d.assign(
        neg_i=d["neg"].astype(np.float64).where(d["improved"]),
        pos_i=d["pos"].astype(np.float64).where(d["improved"]),
    )
    t = (
        _groups(d)
        .agg(
            n_networks=("network_id", "size"),
            baseline_mean=("baseline", "mean"),
            oracle_gain=("oracle_gain", "mean"),
            oracle_gain_sd=("oracle_gain", "std"),
            frac_improved=("improved", "mean"),
            frac_oracle_eta_neg=("neg", "mean"),
            frac_oracle_eta_zero=("zero", "mean"),
            frac_oracle_eta_pos=("pos", "mean"),
            n_improved=("improved", "sum"),
            frac_oracle_eta_neg_improved=("neg_i", "mean"),
            frac_oracle_eta_pos_improved=("pos_i", "mean"),
        )
        .reset_index()
    )
    return _stratum_order(t)


def oracle_eta_distribution(
    frame: pd.DataFrame, networks: pd.DataFrame | None = None
) -> pd.DataFrame:
    """Per (condition, stratum, eta level): ``n_networks`` whose oracle point has that
    eta, ``fraction`` of the stratum's networks, and ``n_improved`` / ``fraction_improved``
    (the same over networks with oracle gain > 0)."""
    n = _networks(frame, networks)
    n = n.assign(improved=n["oracle_gain"] > 0)
    t = (
        _groups(n, [*GROUP, "oracle_eta"])
        .agg(n_networks=("network_id", "size"), n_improved=("improved", "sum"))
        .reset_index()
    )
    t = t.rename(columns={"oracle_eta": "eta"})
    tot = _groups(t).transform("sum")
    t["fraction"] = t["n_networks"] / tot["n_networks"]
    with np.errstate(invalid="ignore", divide="ignore"):
        t["fraction_improved"] = t["n_improved"] / tot["n_improved"].where(tot["n_improved"] > 0)
    return _stratum_order(t, [*GROUP, "eta"])


def regret(fixed_gain: Any, oracle_gain: Any) -> Any:
    """``1 - fixed / oracle``; 1 where the oracle gain is <= 0; NaN where either is NaN."""
    f = np.asarray(fixed_gain, dtype=np.float64)
    o = np.asarray(oracle_gain, dtype=np.float64)
    with np.errstate(invalid="ignore", divide="ignore"):
        r = np.where(o > 0, 1.0 - f / np.where(o > 0, o, 1.0), 1.0)
    r = np.where(np.isnan(o) | np.isnan(f), np.nan, r)
    return r if r.ndim else float(r)


def best_fixed(
    frame: pd.DataFrame, networks: pd.DataFrame | None = None, points: pd.DataFrame | None = None
) -> pd.DataFrame:
    """Per (condition, stratum): the best fixed point ``best_fixed_eta`` /
    ``best_fixed_decay`` / ``best_fixed_plastic``, its mean gain ``best_fixed_gain``, the
    mean ``oracle_gain`` and the ``regret``."""
    pts = point_gains(frame) if points is None else points
    best = _first_max(pts, GROUP, "mean_gain")[[*GROUP, "eta", "decay", "plastic", "mean_gain"]]
    best = best.rename(
        columns={
            "eta": "best_fixed_eta",
            "decay": "best_fixed_decay",
            "plastic": "best_fixed_plastic",
            "mean_gain": "best_fixed_gain",
        }
    )
    o = _groups(_networks(frame, networks))["oracle_gain"].mean().rename("oracle_gain")
    t = best.merge(o.reset_index(), on=GROUP, how="left")
    t["regret"] = regret(t["best_fixed_gain"], t["oracle_gain"])
    return _stratum_order(t)


def split_half(
    frame: pd.DataFrame, networks: pd.DataFrame | None = None, points: pd.DataFrame | None = None
) -> pd.DataFrame:
    """Split-half cross-validated oracle and fixed point per (condition, stratum).

    Columns: ``cv_oracle_gain``, ``cv_fixed_eta``, ``cv_fixed_decay``, ``cv_fixed_gain``,
    ``cv_regret``, ``oracle_gain`` and ``best_fixed_gain`` (in-sample, all episodes),
    ``advantage`` (= oracle - fixed), ``cv_advantage`` (= cv oracle - cv fixed) and
    ``cv_advantage_share`` (= cv_advantage / advantage; NaN when advantage <= 0).
    """
    n = _networks(frame, networks)
    pts = point_gains(frame) if points is None else points
    cvo = _groups(n)["cv_gain"].mean().rename("cv_oracle_gain").reset_index()
    cvf = _first_max(pts, GROUP, "mean_gain_odd")[[*GROUP, "eta", "decay", "mean_gain_even"]]
    cvf = cvf.rename(
        columns={
            "eta": "cv_fixed_eta",
            "decay": "cv_fixed_decay",
            "mean_gain_even": "cv_fixed_gain",
        }
    )
    ins = best_fixed(frame, n, pts)[[*GROUP, "oracle_gain", "best_fixed_gain"]]
    t = cvo.merge(cvf, on=GROUP).merge(ins, on=GROUP)
    t["cv_regret"] = regret(t["cv_fixed_gain"], t["cv_oracle_gain"])
    t["advantage"] = t["oracle_gain"] - t["best_fixed_gain"]
    t["cv_advantage"] = t["cv_oracle_gain"] - t["cv_fixed_gain"]
    adv = t["advantage"].where(t["advantage"] > 0)
    t["cv_advantage_share"] = t["cv_advantage"] / adv
    return _stratum_order(t)


def harm(frame: pd.DataFrame, scale: float = 500.0) -> pd.DataFrame:
    """Per (condition, stratum), over the (network, plastic point) pairs (eta != 0):
    ``n_plastic_pairs``, ``harm_rate`` (fraction with gain < 0), ``harm_mean_gain`` (mean
    gain of the harmed pairs) and ``harm_mean_normalised`` (that / ``scale``)."""
    p = prepare(frame)
    d = p[p["eta"] != 0]
    d = d.assign(harmed=d["gain"] < 0, harmed_gain=d["gain"].where(d["gain"] < 0))
    t = (
        _groups(d)
        .agg(
            n_plastic_pairs=("gain", "size"),
            harm_rate=("harmed", "mean"),
            harm_mean_gain=("harmed_gain", "mean"),
        )
        .reset_index()
    )
    t["harm_mean_normalised"] = t["harm_mean_gain"] / scale
    return _stratum_order(t)


def _d_from_sums(na, sa, qa, nh, sh, qh):
    """Pooled-SD Cohen's d (a minus h) from counts, sums and sums of squares (of values
    shifted near their mean); NaN when a group has < 2 values or the within-group spread
    is 0 (to rounding)."""
    with np.errstate(invalid="ignore", divide="ignore"):
        ssd = (qa - sa * sa / na) + (qh - sh * sh / nh)
        d = (sa / na - sh / nh) / np.sqrt(ssd / (na + nh - 2))
    ok = (na >= 2) & (nh >= 2) & (ssd > 1e-12 * (qa + qh))
    return np.where(ok, d, np.nan)


def _net_sums(codes: np.ndarray, x: np.ndarray, mask: np.ndarray, k: int) -> np.ndarray:
    """Per network (codes 0..k-1): count, sum and sum of squares of ``x[mask]``."""
    c, v = codes[mask], x[mask]
    return np.stack(
        [
            np.bincount(c, minlength=k).astype(np.float64),
            np.bincount(c, v, minlength=k),
            np.bincount(c, v * v, minlength=k),
        ],
        axis=1,
    )


def cohens_d(
    frame: pd.DataFrame, n_boot: int = 1000, seed: int = 0, ci: float = 0.95
) -> pd.DataFrame:
    """Anti-Hebbian (eta < 0) versus Hebbian (eta > 0) gains per (condition, stratum).

    Columns: ``n_anti`` / ``n_hebb`` (pairs), ``mean_gain_anti`` / ``mean_gain_hebb``,
    ``cohens_d`` (pooled SD, positive = anti-Hebbian better), ``d_ci_low`` /
    ``d_ci_high`` (percentile bootstrap over networks), ``mw_u`` / ``mw_p`` (two-sided
    Mann-Whitney U).
    """
    p = prepare(frame)
    p = p.loc[p["eta"] != 0, [*GROUP, "network_id", "eta", "gain"]]
    rows = []
    alpha = (1.0 - ci) / 2.0
    for key, g in _groups(p):
        gain = g["gain"].to_numpy()
        neg = (g["eta"] < 0).to_numpy()
        x = gain - gain.mean()  # shift for precise sums of squares (d is shift-invariant)
        codes, nets = pd.factorize(g["network_id"])
        k = len(nets)
        per_net = np.concatenate(
            [_net_sums(codes, x, neg, k), _net_sums(codes, x, ~neg, k)], axis=1
        )  # (k, 6): count, sum, sum of squares per group
        d = float(_d_from_sums(*per_net.sum(axis=0)))
        lo = hi = np.nan
        if k >= 2 and n_boot > 0 and np.isfinite(d):
            rng = np.random.default_rng(seed)
            boot = np.empty(n_boot)
            batch = max(1, int(1_000_000 // k))
            for b0 in range(0, n_boot, batch):
                b1 = min(n_boot, b0 + batch)
                idx = rng.integers(0, k, size=(b1 - b0, k))
                s = per_net[idx].sum(axis=1)  # (batch, 6)
                boot[b0:b1] = _d_from_sums(*s.T)
            if np.isfinite(boot).any():
                lo, hi = np.nanquantile(boot, [alpha, 1.0 - alpha])
        u = mw_p = np.nan
        a, h = gain[neg], gain[~neg]
        if len(a) and len(h) and np.ptp(gain) > 0:
            res = stats.mannwhitneyu(a, h, alternative="two-sided")
            u, mw_p = float(res.statistic), float(res.pvalue)
        rows.append(
            {
                **dict(zip(GROUP, key, strict=True)),
                "n_networks": k,
                "n_anti": int(neg.sum()),
                "n_hebb": int((~neg).sum()),
                "mean_gain_anti": a.mean() if len(a) else np.nan,
                "mean_gain_hebb": h.mean() if len(h) else np.nan,
                "cohens_d": d,
                "d_ci_low": lo,
                "d_ci_high": hi,
                "mw_u": u,
                "mw_p": mw_p,
            }
        )
    cols = [
        *GROUP,
        "n_networks",
        "n_anti",
        "n_hebb",
        "mean_gain_anti",
        "mean_gain_hebb",
        "cohens_d",
        "d_ci_low",
        "d_ci_high",
        "mw_u",
        "mw_p",
    ]
    return _stratum_order(pd.DataFrame(rows, columns=cols))


def _kruskal(values: np.ndarray, labels: np.ndarray) -> tuple[float, float, float, int]:
    """(H, epsilon^2 = H / (N - 1), p, number of levels) of ``values`` grouped by
    ``labels``; NaNs when undefined (one level, or all values equal)."""
    levels, codes = np.unique(labels, return_inverse=True)
    if len(levels) < 2 or len(values) < 3 or np.ptp(values) == 0:
        return np.nan, np.nan, np.nan, len(levels)
    order = np.argsort(codes, kind="stable")
    groups = np.split(values[order], np.cumsum(np.bincount(codes))[:-1])
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        h, pv = stats.kruskal(*groups)
    return float(h), float(h) / (len(values) - 1), float(pv), len(levels)


def kruskal_table(frame: pd.DataFrame) -> pd.DataFrame:
    """Kruskal-Wallis of the stratum's gains by eta level and by decay level, per
    (condition, stratum): ``n_pairs``, ``kw_eta_H``, ``eps2_eta``, ``kw_eta_p``,
    ``n_eta_levels`` and the same for decay (``kw_decay_H``, ``eps2_decay``, ...)."""
    p = prepare(frame)[[*GROUP, "eta", "decay", "gain"]]
    rows = []
    for key, g in _groups(p):
        gain = g["gain"].to_numpy()
        row = {**dict(zip(GROUP, key, strict=True)), "n_pairs": len(gain)}
        for factor in ("eta", "decay"):
            h, e2, pv, k = _kruskal(gain, g[factor].to_numpy())
            row |= {
                f"kw_{factor}_H": h,
                f"eps2_{factor}": e2,
                f"kw_{factor}_p": pv,
                f"n_{factor}_levels": k,
            }
        rows.append(row)
    cols = [*GROUP, "n_pairs"]
    for f in ("eta", "decay"):
        cols += [f"kw_{f}_H", f"eps2_{f}", f"kw_{f}_p", f"n_{f}_levels"]
    return _stratum_order(pd.DataFrame(rows, columns=cols))


def capture(
    frame: pd.DataFrame, ceiling: float = 500.0, networks: pd.DataFrame | None = None
) -> pd.DataFrame:
    """Ceiling-corrected capture per (condition, stratum): ``mean_headroom`` (mean of
    ``ceiling`` - baseline) and ``capture`` = mean oracle gain / mean headroom (NaN when the
    mean headroom is <= 0)."""
    n = _networks(frame, networks)
    n = n.assign(headroom=ceiling - n["baseline"])
    t = (
        _groups(n)
        .agg(mean_headroom=("headroom", "mean"), oracle_gain=("oracle_gain", "mean"))
        .reset_index()
    )
    t["capture"] = t["oracle_gain"] / t["mean_headroom"].where(t["mean_headroom"] > 0)
    return _stratum_order(t.drop(columns="oracle_gain"))


def transitions(
    frame: pd.DataFrame, top_threshold: float = 475.0, networks: pd.DataFrame | None = None
) -> pd.DataFrame:
    """Per (condition, stratum): ``transition_rate``, the fraction of networks whose mean
    reward at the oracle point is >= ``top_threshold``, and ``frac_baseline_top``, the
    fraction whose frozen mean reward (sweep seeds) already is."""
    n = _networks(frame, networks)
    n = n.assign(top=n["oracle_reward"] >= top_threshold, base_top=n["baseline"] >= top_threshold)
    t = (
        _groups(n)
        .agg(transition_rate=("top", "mean"), frac_baseline_top=("base_top", "mean"))
        .reset_index()
    )
    return _stratum_order(t)


def stratum_table(
    frame: pd.DataFrame,
    ceiling: float = 500.0,
    top_threshold: float = 475.0,
    scale: float = 500.0,
    n_boot: int = 1000,
    seed: int = 0,
    networks: pd.DataFrame | None = None,
    points: pd.DataFrame | None = None,
) -> pd.DataFrame:
    """All per-sweep statistics, one row per (condition, stratum): the columns of
    :func:`oracle_summary`, :func:`best_fixed`, :func:`split_half`, :func:`harm`,
    :func:`cohens_d`, :func:`kruskal_table`, :func:`capture` and :func:`transitions`."""
    p = prepare(frame)
    n = network_table(p) if networks is None else networks
    pts = point_gains(p) if points is None else points
    parts = [
        oracle_summary(p, n),
        best_fixed(p, n, pts).drop(columns="oracle_gain"),
        split_half(p, n, pts).drop(columns=["oracle_gain", "best_fixed_gain"]),
        harm(p, scale),
        cohens_d(p, n_boot, seed).drop(columns="n_networks"),
        kruskal_table(p),
        capture(p, ceiling, n),
        transitions(p, top_threshold, n),
    ]
    t = parts[0]
    for part in parts[1:]:
        t = t.merge(part, on=GROUP, how="left")
    return _stratum_order(t)


# --------------------------------------------------------------------------- across sweeps


def _shared(a: pd.DataFrame, b: pd.DataFrame) -> tuple[pd.DataFrame, pd.DataFrame]:
    """``a`` and ``b`` restricted to the (network_id, eta, decay) points both contain."""
    keys = ["network_id", "eta", "decay"]
    common = a[keys].drop_duplicates().merge(b[keys].drop_duplicates(), on=keys)
    return a.merge(common, on=keys), b.merge(common, on=keys)


def _wilcoxon_p(x: np.ndarray) -> float:
    x = x[np.isfinite(x)]
    if not np.any(x != 0):
        return np.nan
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return float(stats.wilcoxon(x).pvalue)


def adaptation_premium(
    nonstationary: pd.DataFrame, static: pd.DataFrame
) -> tuple[pd.DataFrame, pd.DataFrame]:
    """Non-stationary oracle gain minus static oracle gain, per network and per stratum.

    ``nonstationary`` may hold several conditions (variants / switch steps); each is
    compared with the whole ``static`` frame over the (network, eta, decay) points both
    contain. Returns ``(per_network, per_stratum)``: per network ``condition``,
    ``variant``, ``switch_step``, ``network_id``, ``stratum``, ``ns_oracle_gain``,
    ``static_oracle_gain``, ``premium``; per (condition, stratum) ``n_networks``, the two
    mean oracle gains, ``premium`` (mean), ``premium_median``, ``frac_positive`` and
    ``wilcoxon_p`` (two-sided signed-rank; NaN when every premium is 0).
    """
    ns, st = prepare(nonstationary), prepare(static)
    nets = []
    for cond, g in ns.groupby("condition", observed=True, sort=True):
        mine = st[st["network_id"].isin(g["network_id"].unique())]
        a, b = _shared(g, mine.drop(columns="condition").assign(condition=cond))
        if a.empty:
            continue
        na, nb = network_table(a), network_table(b)
        m = na[
            ["condition", "variant", "switch_step", "network_id", "stratum", "oracle_gain"]
        ].merge(nb[["network_id", "oracle_gain"]], on="network_id", suffixes=("_ns", "_static"))
        nets.append(m)
    cols = [
        "condition",
        "variant",
        "switch_step",
        "network_id",
        "stratum",
        "ns_oracle_gain",
        "static_oracle_gain",
        "premium",
    ]
    if not nets:
        per_net = pd.DataFrame(columns=cols)
    else:
        per_net = pd.concat(nets, ignore_index=True).rename(
            columns={"oracle_gain_ns": "ns_oracle_gain", "oracle_gain_static": "static_oracle_gain"}
        )
        per_net["premium"] = per_net["ns_oracle_gain"] - per_net["static_oracle_gain"]
        per_net = per_net[cols]
    keys = ["condition", "variant", "switch_step", "stratum"]
    per_net = _stratum_order(per_net, ["condition", "stratum", "network_id"])
    t = (
        _groups(per_net.assign(pos=per_net["premium"] > 0), keys)
        .agg(
            n_networks=("network_id", "size"),
            ns_oracle_gain=("ns_oracle_gain", "mean"),
            static_oracle_gain=("static_oracle_gain", "mean"),
            premium=("premium", "mean"),
            premium_median=("premium", "median"),
            frac_positive=("pos", "mean"),
            wilcoxon_p=("premium", lambda s: _wilcoxon_p(s.to_numpy(np.float64))),
        )
        .reset_index()
    )
    return per_net, _stratum_order(t, ["condition", "stratum"])


def weight_change_ratio(frame: pd.DataFrame) -> pd.DataFrame:
    """Phase-2 / phase-1 weight change per (condition, stratum) over the plastic rows and
    the episodes that reached phase 2: ``n_episodes`` (such episodes), ``mean_dw_phase1``,
    ``mean_dw_phase2`` and ``dw_ratio`` = phase 2 / phase 1 (NaN without such episodes)."""
    p = prepare(frame)
    d = p[p["eta"] != 0]
    t = (
        _groups(d)
        .agg(n_episodes=("n_phase2", "sum"), s1=("dw1_sum", "sum"), s2=("dw2_sum", "sum"))
        .reset_index()
    )
    cnt = t["n_episodes"].where(t["n_episodes"] > 0)
    t["mean_dw_phase1"] = t.pop("s1") / cnt
    t["mean_dw_phase2"] = t.pop("s2") / cnt
    t["dw_ratio"] = t["mean_dw_phase2"] / t["mean_dw_phase1"].where(t["mean_dw_phase1"] > 0)
    return _stratum_order(t)


def off_on_retention(off_on: pd.DataFrame, always: pd.DataFrame) -> pd.DataFrame:
    """OFF->ON oracle gain as a share of the always-on oracle gain.

    Each (variant, switch step) of ``off_on`` is paired with the rows of ``always`` of the
    same variant and switch step, over the (network, eta, decay) points both contain.
    Per (variant, switch_step, stratum): ``n_networks``, ``off_on_gain`` / ``always_gain``
    (mean oracle gains), ``retention`` = off_on_gain / always_gain (NaN when always_gain
    <= 0), ``frac_improved_off_on`` and ``frac_improved_always`` (oracle gain > 0).
    """
    oo, al = prepare(off_on), prepare(always)
    parts = []
    keys = ["variant", "switch_step"]
    for (variant, switch), g in oo.groupby(keys, sort=True, dropna=False, observed=True):
        same = (al["variant"] == variant) & (
            (al["switch_step"] == switch) | (al["switch_step"].isna() & pd.isna(switch))
        )
        a, b = _shared(g.assign(condition="x"), al[same].assign(condition="x"))
        if a.empty:
            continue
        na, nb = network_table(a), network_table(b)
        m = na[["network_id", "stratum", "oracle_gain"]].merge(
            nb[["network_id", "oracle_gain"]], on="network_id", suffixes=("_oo", "_al")
        )
        parts.append(m.assign(variant=variant, switch_step=switch))
    cols = [
        "variant",
        "switch_step",
        "stratum",
        "n_networks",
        "off_on_gain",
        "always_gain",
        "retention",
        "frac_improved_off_on",
        "frac_improved_always",
    ]
    if not parts:
        return pd.DataFrame(columns=cols)
    m = pd.concat(parts, ignore_index=True)
    m = m.assign(imp_oo=m["oracle_gain_oo"] > 0, imp_al=m["oracle_gain_al"] > 0)
    t = (
        _groups(m, [*keys, "stratum"])
        .agg(
            n_networks=("network_id", "size"),
            off_on_gain=("oracle_gain_oo", "mean"),
            always_gain=("oracle_gain_al", "mean"),
            frac_improved_off_on=("imp_oo", "mean"),
            frac_improved_always=("imp_al", "mean"),
        )
        .reset_index()
    )
    t["retention"] = t["off_on_gain"] / t["always_gain"].where(t["always_gain"] > 0)
    return _stratum_order(t[cols], [*keys, "stratum"])


def dose_response(
    frame: pd.DataFrame, networks: pd.DataFrame | None = None
) -> tuple[pd.DataFrame, pd.DataFrame]:
    """Oracle gain against the switch step.

    Returns ``(gains, spearman)``: ``gains`` per (variant, protocol, stratum, switch_step)
    with ``n_networks``, ``oracle_gain`` (mean) and ``frac_improved``; ``spearman`` per
    (variant, protocol, stratum) with ``n_switch_steps``, ``rho`` / ``p`` (mean gains
    against switch steps) and ``rho_networks`` / ``p_networks`` (every network's oracle
    gain against its switch step). Rows without a switch step are ignored; rho is NaN
    with fewer than two switch steps or constant gains.
    """
    n = _networks(frame, networks)
    n = n[n["switch_step"].notna()]
    keys = ["variant", "protocol", "stratum"]
    gains = (
        _groups(n.assign(imp=n["oracle_gain"] > 0), [*keys, "switch_step"])
        .agg(
            n_networks=("network_id", "size"),
            oracle_gain=("oracle_gain", "mean"),
            frac_improved=("imp", "mean"),
        )
        .reset_index()
    )
    gains = _stratum_order(gains, [*keys, "switch_step"])

    def rho(x, y):
        if len(np.unique(x)) < 2 or np.ptp(y) == 0:
            return np.nan, np.nan
        r = stats.spearmanr(x, y)
        return float(r.statistic), float(r.pvalue)

    rows = []
    for key, g in _groups(gains, keys):
        nets = n[(n["variant"] == key[0]) & (n["protocol"] == key[1]) & (n["stratum"] == key[2])]
        r, pv = rho(g["switch_step"].to_numpy(), g["oracle_gain"].to_numpy())
        rn, pn = rho(nets["switch_step"].to_numpy(), nets["oracle_gain"].to_numpy())
        rows.append(
            {
                **dict(zip(keys, key, strict=True)),
                "n_switch_steps": len(g),
                "rho": r,
                "p": pv,
                "rho_networks": rn,
                "p_networks": pn,
            }
        )
    cols = [*keys, "n_switch_steps", "rho", "p", "rho_networks", "p_networks"]
    return gains, _stratum_order(pd.DataFrame(rows, columns=cols), keys)


def competence_rates(developmental: pd.DataFrame, random: pd.DataFrame) -> pd.DataFrame:
    """Competence (not weak) of a developmental and a random-graph pool (POOL_SCHEMA
    frames). One row per pool: ``n``, ``n_competent``, ``competent_fraction``,
    ``ratio_vs_random`` (this pool's fraction / the random pool's; inf when the random
    pool has none and this one has some) and ``n_<stratum>`` counts."""
    rows = []
    for name, pool in (("developmental", developmental), ("random", random)):
        s = pool["stratum"].astype(object)
        counts = s.value_counts()
        n = len(s)
        comp = int((s.notna() & (s != "weak")).sum())
        rows.append(
            {
                "pool": name,
                "n": n,
                "n_competent": comp,
                "competent_fraction": comp / n if n else np.nan,
                **{f"n_{k}": int(counts.get(k, 0)) for k in STRATA},
            }
        )
    t = pd.DataFrame(rows)
    rnd = t["competent_fraction"].iloc[1]
    with np.errstate(invalid="ignore", divide="ignore"):
        t["ratio_vs_random"] = np.divide(t["competent_fraction"].to_numpy(), rnd)
    return t[
        [
            "pool",
            "n",
            "n_competent",
            "competent_fraction",
            "ratio_vs_random",
            *[f"n_{k}" for k in STRATA],
        ]
    ]


def unsolved_fraction(
    sweep: pd.DataFrame,
    max_steps: int = 500,
    prepared: pd.DataFrame | None = None,
    networks: pd.DataFrame | None = None,
) -> pd.DataFrame:
    """Fraction of episodes not yet solved at each step t = 0..max_steps, per
    (condition, stratum), for the baseline episodes and the oracle points' episodes.

    ``sweep`` must be the raw frame (``lengths`` and ``baseline_lengths`` lists);
    ``prepared`` / ``networks`` must come from it when given. Columns: ``condition``,
    ``stratum``, ``t``, ``unsolved_baseline``, ``unsolved_oracle``, ``n_episodes``,
    ``n_networks``.
    """
    if "lengths" not in sweep.columns or "baseline_lengths" not in sweep.columns:
        raise ValueError("unsolved_fraction needs the raw sweep's lengths and baseline_lengths")
    n = (
        network_table(prepare(sweep) if prepared is None else prepared)
        if networks is None
        else networks
    )
    t = np.arange(max_steps + 1)

    def curve(lengths: np.ndarray) -> tuple[np.ndarray, int]:
        L = lengths[np.isfinite(lengths)]
        solved = L[L < max_steps].astype(np.int64)
        solved = solved[solved >= 0]
        by_t = np.cumsum(np.bincount(solved, minlength=max_steps + 1)[: max_steps + 1])
        return (1.0 - by_t / len(L) if len(L) else np.full(t.size, np.nan)), len(L)

    parts = []
    for key, g in _groups(n):
        rows = g["oracle_row"].to_numpy()
        u_or, n_ep = curve(_matrix(sweep["lengths"].iloc[rows]).ravel())
        u_b, _ = curve(_matrix(sweep["baseline_lengths"].iloc[rows]).ravel())
        parts.append(
            pd.DataFrame(
                {
                    "condition": key[0],
                    "stratum": key[1],
                    "t": t,
                    "unsolved_baseline": u_b,
                    "unsolved_oracle": u_or,
                    "n_episodes": n_ep,
                    "n_networks": len(g),
                }
            )
        )
    cols = [
        "condition",
        "stratum",
        "t",
        "unsolved_baseline",
        "unsolved_oracle",
        "n_episodes",
        "n_networks",
    ]
    if not parts:
        return pd.DataFrame(columns=cols)
    return _stratum_order(pd.concat(parts, ignore_index=True), [*GROUP, "t"])


# --------------------------------------------------------------------------- the driver

ROLES = ("static", "nonstationary", "off_on", "always", "dose_response", "unsolved")
HEADLINE = (
    "n_networks",
    "oracle_gain",
    "frac_improved",
    "best_fixed_gain",
    "regret",
    "cv_oracle_gain",
    "cv_fixed_gain",
    "cv_regret",
    "cv_advantage_share",
    "harm_rate",
    "harm_mean_normalised",
    "cohens_d",
    "mw_p",
    "eps2_eta",
    "eps2_decay",
    "capture",
    "transition_rate",
    "frac_oracle_eta_neg",
    "frac_oracle_eta_pos",
)


def _names(value: str | Iterable[str] | None) -> list[str]:
    if value is None:
        return []
    return [value] if isinstance(value, str) else list(value)


def _key(*parts: Any) -> str:
    """An MLflow-safe metric name."""
    return ".".join(re.sub(r"[^\w\-]+", "_", str(p)) for p in parts if p not in (None, ""))


def _slug(*parts: Any) -> str:
    """A file-name-safe tag."""
    return "_".join(re.sub(r"[^\w\-]+", "_", str(p)) for p in parts if p not in (None, ""))


def _fmt(v: Any, kind: str = "g") -> str:
    if v is None or v is pd.NA or (isinstance(v, float | np.floating) and math.isnan(v)):
        return "---"
    if isinstance(v, bool | np.bool_):
        return "yes" if v else "no"
    if isinstance(v, int | np.integer):
        return f"{int(v):,}"
    if isinstance(v, float | np.floating):
        if not math.isfinite(v):
            return str(float(v))
        if kind == "%":
            return f"{100 * v:.1f}%"
        if kind == "+":
            return f"{v:+.1f}"
        if kind == "p":
            return f"{v:.2e}" if v < 1e-3 else f"{v:.3f}"
        if kind == "d":
            return f"{v:+.2f}"
        if kind == "3":
            return f"{v:+.3f}"
        return f"{v:.4g}"
    return str(v)


def markdown_table(table: pd.DataFrame, columns: Mapping[str, tuple[str, str]]) -> str:
    """A Markdown table of ``table``: ``columns`` maps a column to (header, format) with
    format one of ``g`` (general), ``%`` (fraction as percent), ``+`` (signed, 1 decimal),
    ``d`` / ``3`` (signed, 2 / 3 decimals), ``p`` (p-value). NaN cells print ``---``."""
    cols = [c for c in columns if c in table.columns]
    lines = [
        "| " + " | ".join(columns[c][0] for c in cols) + " |",
        "|" + "|".join("---" for _ in cols) + "|",
    ]
    for rec in table[cols].itertuples(index=False):
        lines.append(
            "| " + " | ".join(_fmt(v, columns[c][1]) for c, v in zip(cols, rec, strict=True)) + " |"
        )
    return "\n".join(lines)


STRATUM_COLUMNS = {
    "condition": ("Condition", "g"),
    "stratum": ("Stratum", "g"),
    "n_networks": ("N", "g"),
    "baseline_mean": ("Baseline", "g"),
    "oracle_gain": ("Oracle Δr", "+"),
    "frac_improved": ("% Impr.", "%"),
    "best_fixed_eta": ("Best η", "g"),
    "best_fixed_decay": ("Best λ", "g"),
    "best_fixed_gain": ("Fixed Δr", "+"),
    "regret": ("Regret", "%"),
}
CV_COLUMNS = {
    "condition": ("Condition", "g"),
    "stratum": ("Stratum", "g"),
    "cv_oracle_gain": ("CV oracle Δr", "+"),
    "cv_fixed_eta": ("CV fixed η", "g"),
    "cv_fixed_decay": ("CV fixed λ", "g"),
    "cv_fixed_gain": ("CV fixed Δr", "+"),
    "cv_regret": ("CV regret", "%"),
    "cv_advantage_share": ("Advantage kept", "%"),
}
HARM_COLUMNS = {
    "condition": ("Condition", "g"),
    "stratum": ("Stratum", "g"),
    "n_plastic_pairs": ("Plastic pairs", "g"),
    "harm_rate": ("Harm rate", "%"),
    "harm_mean_gain": ("Mean harm Δr", "+"),
    "harm_mean_normalised": ("Normalised", "3"),
    "capture": ("Capture", "%"),
    "transition_rate": ("Reach top", "%"),
    "frac_baseline_top": ("Top at baseline", "%"),
}
D_COLUMNS = {
    "condition": ("Condition", "g"),
    "stratum": ("Stratum", "g"),
    "cohens_d": ("d", "d"),
    "d_ci_low": ("CI low", "d"),
    "d_ci_high": ("CI high", "d"),
    "mw_p": ("MW p", "p"),
    "eps2_eta": ("ε² η", "%"),
    "kw_eta_p": ("p η", "p"),
    "eps2_decay": ("ε² λ", "%"),
    "kw_decay_p": ("p λ", "p"),
}
ETA_COLUMNS = {
    "condition": ("Condition", "g"),
    "stratum": ("Stratum", "g"),
    "frac_oracle_eta_neg": ("Oracle η<0", "%"),
    "frac_oracle_eta_zero": ("η=0", "%"),
    "frac_oracle_eta_pos": ("η>0", "%"),
    "n_improved": ("Improved", "g"),
    "frac_oracle_eta_neg_improved": ("η<0 (impr.)", "%"),
    "frac_oracle_eta_pos_improved": ("η>0 (impr.)", "%"),
}


def _resolve_roles(
    roles: Mapping[str, Any] | None,
    sweeps: Mapping[str, Any],
    prepared: Mapping[str, pd.DataFrame],
    ceiling: float,
) -> dict[str, list]:
    roles = dict(roles or {})
    unknown = set(roles) - set(ROLES)
    if unknown:
        raise ValueError(f"unknown role(s) {sorted(unknown)}; roles are {ROLES}")
    out = {r: _names(roles.get(r)) for r in ROLES}
    for role, names in out.items():
        bad = [n for n in names if n not in sweeps]
        if bad:
            raise ValueError(f"role {role!r} names unknown sweep(s) {bad}")
    if "dose_response" not in roles:
        out["dose_response"] = [
            name
            for name, p in prepared.items()
            if (
                p.groupby(["variant", "protocol"], observed=True)["switch_step"].nunique() > 1
            ).any()
        ]
    if "unsolved" not in roles and ceiling <= 0:
        out["unsolved"] = [
            n
            for n, f in sweeps.items()
            if "lengths" in f.columns and "baseline_lengths" in f.columns
        ]
    if len(out["static"]) > 1:
        raise ValueError("role 'static' takes one sweep")
    return out


def _split_pools(pools: Mapping[str, pd.DataFrame]) -> tuple[pd.DataFrame, pd.DataFrame]:
    if "developmental" in pools and "random" in pools:
        return pools["developmental"], pools["random"]
    if len(pools) == 1:
        (pool,) = pools.values()
        src = pool["source"].astype(object)
        return pool[src != "random"], pool[src == "random"]
    raise ValueError(
        "pools: give {'developmental': df, 'random': df} or one frame whose "
        "'source' column tells them apart"
    )


def analyze(
    sweeps: Mapping[str, pd.DataFrame],
    out_dir: str | Path,
    pools: Mapping[str, pd.DataFrame] | None = None,
    roles: Mapping[str, str | Iterable[str]] | None = None,
    ceiling: float = 500.0,
    top_threshold: float = 475.0,
    scale: float = 500.0,
    max_steps: int = 500,
    n_boot: int = 1000,
    seed: int = 0,
    figures: bool = True,
) -> dict[str, float]:
    """Compute every statistic, write ``tables/*.csv``, ``report.md`` and ``figures/*.png``
    under ``out_dir``, and return the headline metrics as a flat {name: float} dict.

    ``sweeps`` maps a sweep name to its frame (raw or prepared; raw is needed for the
    unsolved-fraction curves). Per sweep, whatever the roles: the per-(condition, stratum)
    statistics of :func:`stratum_table`, the per-point gains, the oracle point per network
    and the oracle-eta distribution, plus figures (one heatmap per condition and stratum,
    Cohen's d, oracle eta).

    ``roles`` (all optional; a value is a sweep name or a list of names) enables the
    cross-sweep statistics:

    * ``static`` (one sweep) with ``nonstationary`` (one or more; each condition, i.e.
      variant / switch step, separately): the adaptation premium, and the phase-2 /
      phase-1 weight-change ratio of the non-stationary sweeps;
    * ``off_on`` with ``always``: OFF->ON retention, paired by (variant, switch step);
    * ``dose_response``: default every sweep with several switch steps for one (variant,
      protocol);
    * ``unsolved``: the sweeps whose unsolved-fraction curves are drawn; default every raw
      sweep when ``ceiling`` <= 0 (Acrobot), else none.

    ``pools``: ``{"developmental": pool, "random": pool}`` (or one pool frame holding both
    sources, told apart by ``source == "random"``) for the competence rates.

    ``ceiling`` (CartPole 500, Acrobot 0), ``top_threshold`` (the top stratum's lower bound:
    CartPole 475, Acrobot -100), ``scale`` (harm normaliser, 500), ``max_steps`` (episode
    cap, for the unsolved curves), ``n_boot`` / ``seed`` (Cohen's d bootstrap).

    Metric names: ``<sweep>.<condition>.<stratum>.<statistic>`` (the condition is left out
    for a single-condition sweep) for the :data:`HEADLINE` statistics;
    ``premium.<condition>.<stratum>.{premium,wilcoxon_p}``,
    ``dw_ratio.<sweep>.<condition>.<stratum>``,
    ``retention.<variant>_s<switch>.<stratum>.{retention,frac_improved_off_on}``,
    ``dose.<sweep>.<variant>[.off_on].<stratum>.{rho,p}`` and
    ``competence.{developmental,random,ratio}``. Non-finite values are left out.
    """
    from . import analysis_figures as F

    out = Path(out_dir)
    tables_dir, fig_dir = out / "tables", out / "figures"
    tables_dir.mkdir(parents=True, exist_ok=True)
    if figures:
        fig_dir.mkdir(parents=True, exist_ok=True)
    if not sweeps:
        raise ValueError("analyze needs at least one sweep")
    prepared = {name: prepare(f) for name, f in sweeps.items()}
    role = _resolve_roles(roles, sweeps, prepared, ceiling)
    metrics: dict[str, float] = {}
    report = ["# Plasticity sweep analysis", ""]
    collected: dict[str, list[pd.DataFrame]] = {}
    fig_paths: list[Path] = []

    def put(name, value):
        try:
            v = float(value)
        except (TypeError, ValueError):
            return
        if math.isfinite(v):
            metrics[name] = v

    def keep(table_name, sweep, table):
        collected.setdefault(table_name, []).append(
            table.assign(sweep=sweep)[["sweep", *table.columns]] if sweep is not None else table
        )

    def link(path):
        fig_paths.append(path)
        return f"![{path.stem}](figures/{path.name})"

    for name, p in prepared.items():
        nets = network_table(p)
        pts = point_gains(p)
        st = stratum_table(p, ceiling, top_threshold, scale, n_boot, seed, nets, pts)
        dist = oracle_eta_distribution(p, nets)
        keep("strata", name, st)
        keep("points", name, pts)
        keep("oracle_eta", name, dist)
        keep("network_oracle", name, nets)
        conds = list(st["condition"].astype(str).unique())
        # the paper's "---": no fixed plastic setting helps (frozen point best, or gain <= 0)
        shown = st.copy()
        frozen = ~shown["best_fixed_plastic"].astype(bool) | (shown["best_fixed_gain"] <= 0)
        shown.loc[frozen, ["best_fixed_eta", "best_fixed_decay"]] = np.nan
        for rec in st.to_dict("records"):
            cond = rec["condition"] if len(conds) > 1 else None
            for col in HEADLINE:
                put(_key(name, cond, rec["stratum"], col), rec.get(col))
        report += [
            f"## Sweep `{name}`",
            "",
            f"{nets['network_id'].nunique():,} networks, {len(p):,} rows, "
            f"{pts[['eta', 'decay']].drop_duplicates().shape[0]} grid points, "
            f"conditions: {', '.join(conds)}.",
            "",
            "### Oracle, best fixed point and regret",
            "",
            markdown_table(shown, STRATUM_COLUMNS),
            "",
            "### Split-half cross-validation (choose on odd episodes, score on even)",
            "",
            markdown_table(st, CV_COLUMNS),
            "",
            "### Harm, ceiling-corrected capture and stratum transitions",
            "",
            markdown_table(st, HARM_COLUMNS),
            "",
            "### Anti-Hebbian vs Hebbian (Cohen's d) and Kruskal-Wallis ε²",
            "",
            markdown_table(st, D_COLUMNS),
            "",
            "### Oracle η sign",
            "",
            markdown_table(st, ETA_COLUMNS),
            "",
        ]
        if figures:
            for cond in conds:
                tag = _slug(name, cond if len(conds) > 1 else None)
                sub_pts = pts[pts["condition"] == cond]
                sub_st = st[st["condition"] == cond]
                for stratum in sub_pts["stratum"].astype(str).unique():
                    path = F.heatmap_figure(
                        sub_pts,
                        stratum,
                        fig_dir / f"heatmap_{tag}_{stratum}.png",
                        title=f"{name} {cond}: {stratum} mean Δr",
                    )
                    report.append(link(path))
                report.append(
                    link(
                        F.cohens_d_figure(
                            sub_st, fig_dir / f"cohens_d_{tag}.png", title=f"{name} {cond}"
                        )
                    )
                )
                report.append(
                    link(
                        F.oracle_eta_figure(
                            dist[dist["condition"] == cond],
                            fig_dir / f"oracle_eta_{tag}.png",
                            title=f"{name} {cond}",
                        )
                    )
                )
            report.append("")

    # ---- cross-sweep statistics
    if role["static"] and role["nonstationary"]:
        static = prepared[role["static"][0]]
        ns = pd.concat([prepared[n] for n in role["nonstationary"]], ignore_index=True)
        per_net, prem = adaptation_premium(ns, static)
        keep("adaptation_premium", None, prem)
        keep("adaptation_premium_networks", None, per_net)
        for rec in prem.to_dict("records"):
            put(_key("premium", rec["condition"], rec["stratum"], "premium"), rec["premium"])
            put(_key("premium", rec["condition"], rec["stratum"], "wilcoxon_p"), rec["wilcoxon_p"])
        report += [
            "## Adaptation premium (non-stationary minus static oracle gain)",
            "",
            markdown_table(
                prem,
                {
                    "condition": ("Condition", "g"),
                    "stratum": ("Stratum", "g"),
                    "n_networks": ("N", "g"),
                    "ns_oracle_gain": ("NS oracle Δr", "+"),
                    "static_oracle_gain": ("Static oracle Δr", "+"),
                    "premium": ("Premium", "+"),
                    "premium_median": ("Median", "+"),
                    "frac_positive": ("% positive", "%"),
                    "wilcoxon_p": ("Wilcoxon p", "p"),
                },
            ),
            "",
        ]
        if figures and not prem.empty:
            report += [
                link(F.adaptation_premium_figure(prem, fig_dir / "adaptation_premium.png")),
                "",
            ]
    if role["nonstationary"]:
        dw = []
        for n in role["nonstationary"]:
            w = weight_change_ratio(prepared[n])
            dw.append(w.assign(sweep=n)[["sweep", *w.columns]])
            for rec in w.to_dict("records"):
                put(_key("dw_ratio", n, rec["condition"], rec["stratum"]), rec["dw_ratio"])
        dw = pd.concat(dw, ignore_index=True)
        keep("weight_change", None, dw)
        report += [
            "## Weight change after the switch (phase 2 / phase 1 mean |Δw|)",
            "",
            markdown_table(
                dw,
                {
                    "sweep": ("Sweep", "g"),
                    "condition": ("Condition", "g"),
                    "stratum": ("Stratum", "g"),
                    "n_episodes": ("Episodes", "g"),
                    "mean_dw_phase1": ("Phase 1", "g"),
                    "mean_dw_phase2": ("Phase 2", "g"),
                    "dw_ratio": ("Ratio", "g"),
                },
            ),
            "",
        ]
    if role["off_on"] and role["always"]:
        oo = pd.concat([prepared[n] for n in role["off_on"]], ignore_index=True)
        al = pd.concat([prepared[n] for n in role["always"]], ignore_index=True)
        ret = off_on_retention(oo[oo["protocol"] == "off_on"], al[al["protocol"] != "off_on"])
        keep("off_on_retention", None, ret)
        for rec in ret.to_dict("records"):
            tag = condition_label(rec["variant"], rec["switch_step"], None)
            put(_key("retention", tag, rec["stratum"], "retention"), rec["retention"])
            put(
                _key("retention", tag, rec["stratum"], "frac_improved_off_on"),
                rec["frac_improved_off_on"],
            )
        report += [
            "## OFF→ON retention",
            "",
            markdown_table(
                ret,
                {
                    "variant": ("Variant", "g"),
                    "switch_step": ("Switch", "g"),
                    "stratum": ("Stratum", "g"),
                    "n_networks": ("N", "g"),
                    "off_on_gain": ("OFF→ON Δr", "+"),
                    "always_gain": ("Always-on Δr", "+"),
                    "retention": ("Retention", "%"),
                    "frac_improved_off_on": ("% impr. OFF→ON", "%"),
                    "frac_improved_always": ("% impr. always", "%"),
                },
            ),
            "",
        ]
    for n in role["dose_response"]:
        gains, rho = dose_response(prepared[n])
        keep("dose_response", n, gains)
        keep("dose_response_spearman", n, rho)
        for rec in rho.to_dict("records"):
            proto = "off_on" if rec["protocol"] == "off_on" else None
            put(_key("dose", n, rec["variant"], proto, rec["stratum"], "rho"), rec["rho"])
            put(_key("dose", n, rec["variant"], proto, rec["stratum"], "p"), rec["p"])
        report += [
            f"## Dose-response `{n}` (oracle Δr by switch step)",
            "",
            markdown_table(
                gains,
                {
                    "variant": ("Variant", "g"),
                    "protocol": ("Protocol", "g"),
                    "stratum": ("Stratum", "g"),
                    "switch_step": ("Switch", "g"),
                    "n_networks": ("N", "g"),
                    "oracle_gain": ("Oracle Δr", "+"),
                    "frac_improved": ("% Impr.", "%"),
                },
            ),
            "",
            markdown_table(
                rho,
                {
                    "variant": ("Variant", "g"),
                    "protocol": ("Protocol", "g"),
                    "stratum": ("Stratum", "g"),
                    "n_switch_steps": ("Switch steps", "g"),
                    "rho": ("Spearman ρ", "d"),
                    "p": ("p", "p"),
                    "rho_networks": ("ρ (networks)", "d"),
                    "p_networks": ("p", "p"),
                },
            ),
            "",
        ]
        if figures and not gains.empty:
            report += [
                link(
                    F.dose_response_figure(
                        gains, fig_dir / f"dose_response_{_slug(n)}.png", title=n
                    )
                ),
                "",
            ]
    for n in role["unsolved"]:
        curves = unsolved_fraction(sweeps[n], max_steps, prepared[n])
        keep("unsolved", n, curves)
        at = curves[curves["t"].isin([max_steps * k // 5 for k in range(1, 6)])]
        report += [
            f"## Unsolved fraction `{n}`",
            "",
            markdown_table(
                at,
                {
                    "condition": ("Condition", "g"),
                    "stratum": ("Stratum", "g"),
                    "t": ("Step", "g"),
                    "unsolved_baseline": ("Baseline", "%"),
                    "unsolved_oracle": ("Oracle", "%"),
                    "n_episodes": ("Episodes", "g"),
                },
            ),
            "",
        ]
        if figures and not curves.empty:
            p = prepared[n]
            for cond in curves["condition"].astype(str).unique():
                sw = p.loc[p["condition"] == cond, "switch_step"].dropna().unique()
                path = F.unsolved_figure(
                    curves[curves["condition"] == cond],
                    fig_dir / f"unsolved_{_slug(n, cond)}.png",
                    switch_step=float(sw[0]) if len(sw) == 1 else None,
                    title=f"{n} {cond}",
                )
                report.append(link(path))
            report.append("")
    if pools:
        dev, rnd = _split_pools(pools)
        comp = competence_rates(dev, rnd)
        keep("competence", None, comp)
        put("competence.developmental", comp["competent_fraction"].iloc[0])
        put("competence.random", comp["competent_fraction"].iloc[1])
        put("competence.ratio", comp["ratio_vs_random"].iloc[0])
        report += [
            "## Competence of developmental vs random networks",
            "",
            markdown_table(
                comp,
                {
                    "pool": ("Pool", "g"),
                    "n": ("N", "g"),
                    "n_competent": ("Competent", "g"),
                    "competent_fraction": ("Fraction", "%"),
                    "ratio_vs_random": ("Ratio vs random", "g"),
                    **{f"n_{k}": (k, "g") for k in STRATA},
                },
            ),
            "",
        ]

    for table_name, parts in collected.items():
        pd.concat(parts, ignore_index=True).to_csv(tables_dir / f"{table_name}.csv", index=False)
    (out / "report.md").write_text("\n".join(report) + "\n")
    return metrics
