"""Analysis of a sweep over any rule's named parameters (issue 12).

Input: the sweep's rows (``pandas.read_parquet(sweep_dir)``; one row per network x switch
step x grid point, per-episode lists over the sweep's seeds) and the grid's parameter
names. A grid point is (eta, decay, every named parameter); a unit is (network,
switch step). Per unit the gain of a point is mean(rewards) - mean(baseline_rewards).

* oracle: per unit the best point's gain (first maximum in grid order); ``oracle_gain``
  its mean over units.
* fixed: the one point of best mean gain over units; ``regret`` = oracle - that point's
  gain per unit (mean), ``harm`` = the fraction of units the fixed point makes worse.
* split-half CV: per unit the best point on the first half of the seeds, scored on the
  second half (``cv_gain``; its shortfall from the second half's own oracle is
  ``cv_regret``).
* per parameter (eta, decay and each named one) and value: the mean gain over points and
  units, the per-unit best gain restricted to the value, and the paired effect size d_z
  of the per-unit mean gain at the value against the reference value (the rule's default,
  or the value nearest 0 for eta / decay) with a 95% bootstrap-free normal CI.
* sign analysis, every parameter with both signs on its axis: per unit the best gain over
  the negative values against the best over the positive ones; a two-sided sign test.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd
from scipy.stats import binomtest

from ..plasticity.rules import get_rule


def _gains(rows: pd.DataFrame, sl: slice | None = None) -> np.ndarray:
    def m(values):
        v = np.asarray(values, dtype=np.float64)
        return v[sl].mean() if sl is not None else v.mean()

    return np.array(
        [m(r) - m(b) for r, b in zip(rows["rewards"], rows["baseline_rewards"], strict=True)]
    )


def _reference(rule: str, name: str, values: np.ndarray) -> float:
    r = get_rule(rule)
    if name in r.params:
        default = r.defaults[r.params.index(name)]
        if np.any(values == default):
            return float(default)
    return float(values[np.argmin(np.abs(values))])


def analyze_rule_grid(rows: pd.DataFrame, params: list[str], rule: str) -> dict[str, pd.DataFrame]:
    """The tables described in the module docstring (name -> DataFrame)."""
    keys = ["eta", "decay", *params]
    d = rows.copy()
    d["switch_step"] = d["switch_step"].fillna(-1)
    n_seeds = len(d["rewards"].iloc[0])
    half = n_seeds // 2
    d["gain"] = _gains(d)
    d["gain_a"] = _gains(d, slice(0, half)) if half else d["gain"]
    d["gain_b"] = _gains(d, slice(half, None)) if half else d["gain"]
    unit = ["network_id", "switch_step"]
    table = d.pivot_table(index=unit, columns=keys, values="gain", aggfunc="first", sort=True)
    ta = d.pivot_table(index=unit, columns=keys, values="gain_a", aggfunc="first", sort=True)
    tb = d.pivot_table(index=unit, columns=keys, values="gain_b", aggfunc="first", sort=True)
    G, A, B = table.to_numpy(), ta.to_numpy(), tb.to_numpy()
    oracle = G.max(axis=1)
    best_fixed = int(np.argmax(G.mean(axis=0)))
    fixed = G[:, best_fixed]
    pick = A.argmax(axis=1)
    cv = B[np.arange(B.shape[0]), pick]
    summary = pd.DataFrame([{
        "rule": rule,
        "units": G.shape[0],
        "points": G.shape[1],
        "oracle_gain": oracle.mean(),
        "fixed_gain": fixed.mean(),
        **{f"fixed_{k}": v for k, v in zip(keys, table.columns[best_fixed], strict=True)},
        "regret": (oracle - fixed).mean(),
        "harm": float((fixed < 0).mean()),
        "improved": float((oracle > 0).mean()),
        "cv_gain": cv.mean(),
        "cv_regret": (B.max(axis=1) - cv).mean(),
    }])  # fmt: skip
    effects, signs = [], []
    cols = table.columns.to_frame(index=False)
    for name in keys:
        values = np.sort(cols[name].unique())
        ref = _reference(rule, name, values)
        ref_mean = G[:, (cols[name] == ref).to_numpy()].mean(axis=1)
        for v in values:
            sel = (cols[name] == v).to_numpy()
            diff = G[:, sel].mean(axis=1) - ref_mean
            sd = diff.std(ddof=1) if diff.size > 1 else np.nan
            dz = diff.mean() / sd if sd and np.isfinite(sd) and sd > 0 else 0.0
            se = np.sqrt(1.0 / max(diff.size, 1) + dz**2 / (2 * max(diff.size, 1)))
            effects.append({
                "parameter": name, "value": float(v), "reference": ref,
                "mean_gain": G[:, sel].mean(), "best_gain": G[:, sel].max(axis=1).mean(),
                "d_z": dz, "d_z_low": dz - 1.96 * se, "d_z_high": dz + 1.96 * se,
            })  # fmt: skip
        if (values < 0).any() and (values > 0).any():
            neg = G[:, (cols[name] < 0).to_numpy()].max(axis=1)
            pos = G[:, (cols[name] > 0).to_numpy()].max(axis=1)
            n_neg, n_pos = int((neg > pos).sum()), int((pos > neg).sum())
            p = binomtest(n_neg, n_neg + n_pos).pvalue if n_neg + n_pos else 1.0
            signs.append({
                "parameter": name, "negative_better": n_neg, "positive_better": n_pos,
                "ties": int((neg == pos).sum()), "sign_test_p": p,
            })  # fmt: skip
    sign_cols = ["parameter", "negative_better", "positive_better", "ties", "sign_test_p"]
    return {
        "summary": summary,
        "effects": pd.DataFrame(effects),
        "signs": pd.DataFrame(signs, columns=sign_cols),
    }


def write_rule_analysis(sweep_dir, out_dir, params: list[str], rule: str) -> dict:
    """Read a sweep, analyse it, write ``<out_dir>/rule_*.csv`` and a short markdown."""
    rows = pd.read_parquet(sweep_dir)
    tables = analyze_rule_grid(rows, params, rule)
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    for name, df in tables.items():
        df.to_csv(out / f"rule_{name}.csv", index=False)
    s = tables["summary"].iloc[0]
    lines = [
        f"# Rule sweep: {rule} over {', '.join(['eta', 'decay', *params])}",
        "",
        f"{int(s.units)} units x {int(s.points)} points. Oracle gain {s.oracle_gain:.3f}, "
        f"best fixed point gain {s.fixed_gain:.3f} (regret {s.regret:.3f}, harm "
        f"{s.harm:.1%}), split-half CV gain {s.cv_gain:.3f}.",
    ]
    (out / "rule_report.md").write_text("\n".join(lines) + "\n")
    return tables
