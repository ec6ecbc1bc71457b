"""MorphoNAS vs the uniform (published) and matched (EXTENSIONS.md E4) random-RNN
controls: competence rates and plasticity benefit with 95% confidence intervals.

Inputs are plain DataFrames, so the analysis report can call these on what it already
reads: pools as ``runs.pool.read_pool`` returns them (columns ``stratum``, ``source``)
and sweeps as ``pandas.read_parquet(sweep_dir)`` (``runs/schema.SWEEP_SCHEMA``), each
keyed by a name (e.g. ``{"morphonas": ..., "uniform": ..., "matched": ...}``).

* competence rate: the share of a pool's networks whose baseline stratum is not
  ``weak``; Wilson score interval; the difference to the reference (first) pool with
  Newcombe's hybrid score interval (method 10);
* plasticity benefit: per network (and variant / switch step / protocol) the oracle gain
  = max over the sweep's grid points of mean plastic reward - mean baseline reward (the
  frozen network on the same episodes, eta = 0 rows included, so >= 0); per sweep its
  mean with a percentile bootstrap interval and the share of networks improved (gain > 0,
  Wilson); the difference of means to the reference sweep with a bootstrap interval
  (networks resampled independently in each group). Rows for all networks and for the
  competent (non-weak) ones only.
"""

from __future__ import annotations

import numpy as np
import pandas as pd
from pandas.api.types import is_numeric_dtype
from scipy import stats

Z95 = float(stats.norm.ppf(0.975))
UNIT = ["network_id", "variant", "switch_step", "protocol"]


def wilson(k: int, n: int, z: float = Z95) -> tuple[float, float]:
    if n == 0:
        return (np.nan, np.nan)
    p = k / n
    den = 1 + z * z / n
    centre = (p + z * z / (2 * n)) / den
    half = z * np.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / den
    lo = 0.0 if k == 0 else max(0.0, centre - half)  # exact at the ends
    hi = 1.0 if k == n else min(1.0, centre + half)
    return (float(lo), float(hi))


def newcombe(k1: int, n1: int, k2: int, n2: int) -> tuple[float, float]:
    """95% interval of p1 - p2 (Newcombe 1998, method 10)."""
    if not (n1 and n2):
        return (np.nan, np.nan)
    p1, p2 = k1 / n1, k2 / n2
    l1, u1 = wilson(k1, n1)
    l2, u2 = wilson(k2, n2)
    d = p1 - p2
    lo = d - np.sqrt((p1 - l1) ** 2 + (u2 - p2) ** 2)
    hi = d + np.sqrt((u1 - p1) ** 2 + (p2 - l2) ** 2)
    return (float(lo), float(hi))


def competence_rates(pools: dict[str, pd.DataFrame]) -> pd.DataFrame:
    """Per pool: networks, competent, rate, Wilson CI; difference to the first pool."""
    rows = []
    ref = None
    for name, pool in pools.items():
        n = len(pool)
        k = int((pool["stratum"] != "weak").sum())
        lo, hi = wilson(k, n)
        row = {"pool": name, "networks": n, "competent": k,
               "rate": k / n if n else np.nan, "ci_low": lo, "ci_high": hi}  # fmt: skip
        if ref is None:
            ref = (name, k, n)
            row |= {"diff_vs": name, "diff": 0.0, "diff_ci_low": 0.0, "diff_ci_high": 0.0}
        else:
            dlo, dhi = newcombe(k, n, ref[1], ref[2])
            row |= {"diff_vs": ref[0], "diff": row["rate"] - ref[1] / ref[2],
                    "diff_ci_low": dlo, "diff_ci_high": dhi}  # fmt: skip
        rows.append(row)
    return pd.DataFrame(rows)


def oracle_gains(sweep: pd.DataFrame) -> pd.DataFrame:
    """One row per network unit: ``stratum``, ``oracle_gain`` (>= 0 when the grid has
    eta = 0), ``oracle_eta``, ``oracle_decay`` (the first maximal point in file order)."""
    f = sweep.copy()
    f["gain"] = f["rewards"].map(np.mean) - f["baseline_rewards"].map(np.mean)
    keys = [c for c in UNIT if c in f.columns]
    f["_order"] = np.arange(len(f))
    # numeric keys only: a missing string key stays missing (pandas will not fill a str
    # column with an int)
    f = f.fillna({c: -1 for c in keys if c != "network_id" and is_numeric_dtype(f[c])})
    best = f.sort_values(["gain", "_order"], ascending=[False, True]).drop_duplicates(
        keys, keep="first"
    )
    best = best.sort_values("_order")
    return (
        best[[*keys, "stratum", "gain", "eta", "decay"]]
        .rename(columns={"gain": "oracle_gain", "eta": "oracle_eta", "decay": "oracle_decay"})
        .reset_index(drop=True)
    )


def _boot_mean(x: np.ndarray, rng, n_boot: int) -> np.ndarray:
    idx = rng.integers(0, x.size, size=(n_boot, x.size))
    return x[idx].mean(axis=1)


def plasticity_benefit(
    sweeps: dict[str, pd.DataFrame], n_boot: int = 10_000, seed: int = 42
) -> pd.DataFrame:
    """Per sweep x subset (all / competent): mean oracle gain with bootstrap CI, share
    improved with Wilson CI, difference of means to the first sweep with bootstrap CI."""
    rng = np.random.default_rng(seed)
    gains = {name: oracle_gains(s) for name, s in sweeps.items()}
    rows = []
    for subset in ("all", "competent"):
        ref_name, ref_boot, ref_mean = None, None, None
        for name, g in gains.items():
            x = g["oracle_gain"].to_numpy(dtype=np.float64)
            if subset == "competent":
                x = g.loc[g.stratum != "weak", "oracle_gain"].to_numpy(dtype=np.float64)
            row = {"sweep": name, "subset": subset, "networks": int(x.size)}
            if x.size == 0:
                rows.append(row)
                continue
            boot = _boot_mean(x, rng, n_boot)
            k = int((x > 0).sum())
            lo, hi = wilson(k, x.size)
            row |= {
                "mean_gain": float(x.mean()),
                "ci_low": float(np.percentile(boot, 2.5)),
                "ci_high": float(np.percentile(boot, 97.5)),
                "median_gain": float(np.median(x)),
                "improved": k / x.size, "improved_ci_low": lo, "improved_ci_high": hi,
            }  # fmt: skip
            if ref_name is None:
                ref_name, ref_boot, ref_mean = name, boot, float(x.mean())
            else:
                diff = boot - ref_boot
                row |= {
                    "diff_vs": ref_name,
                    "diff": float(x.mean()) - ref_mean,
                    "diff_ci_low": float(np.percentile(diff, 2.5)),
                    "diff_ci_high": float(np.percentile(diff, 97.5)),
                }
            rows.append(row)
    return pd.DataFrame(rows)


def controls_markdown(rates: pd.DataFrame | None, benefit: pd.DataFrame | None) -> str:
    """A report section for the two tables (either may be None)."""

    def table(df: pd.DataFrame) -> str:
        cols = list(df.columns)
        lines = ["| " + " | ".join(cols) + " |", "|" + "---|" * len(cols)]
        for _, r in df.iterrows():
            lines.append(
                "| " + " | ".join(f"{v:.4g}" if isinstance(v, float) else str(v) for v in r) + " |"
            )
        return "\n".join(lines) + "\n"

    parts = ["## MorphoNAS vs random-RNN controls (uniform, matched)\n"]
    if rates is not None:
        parts += [
            "Competence rate = share of non-weak networks; 95% Wilson intervals; "
            "differences to the first pool with Newcombe's hybrid score interval.\n",
            table(rates),
        ]
    if benefit is not None:
        parts += [
            "Plasticity benefit = per network the oracle gain (best grid point's mean reward "
            "minus the frozen baseline's); mean with a 95% percentile bootstrap interval, "
            "share improved with Wilson intervals, difference of means to the first sweep "
            "with a bootstrap interval.\n",
            table(benefit),
        ]
    return "\n".join(parts)
