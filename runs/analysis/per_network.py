"""Per-network results: each network's oracle point, its eta != 0 oracle and split-half
choice (:func:`network_table`), computed once and passed to the per-stratum and
cross-sweep statistics through their ``networks=`` arguments."""

from __future__ import annotations

import numpy as np
import pandas as pd

from .preparing import GROUP, UNIT, _first_max, _stratum_order, prepare

# --------------------------------------------------------------------------- per network


def network_table(frame: pd.DataFrame) -> pd.DataFrame:
    """One row per network (condition, network_id).

    Columns: ``condition``, ``network_id``, ``stratum``, ``source``, ``variant``,
    ``switch_step``, ``protocol``, ``n_points``;

    * the oracle O(n) = max over every grid point, eta = 0 included (STATISTICS.md 0), at
      the first maximal row in file order: ``oracle_gain``, ``oracle_eta``,
      ``oracle_decay``, ``oracle_reward`` (mean plastic reward there), ``oracle_row`` (its
      position in the raw sweep) and ``baseline`` (that row's baseline mean reward);
    * ``oracle_sign``: -1 / 0 / +1, the sign of the oracle eta with the T18 rule: 0 when an
      eta = 0 row attains the maximum (eta = 0 wins ties, so a network with O(n) = 0 is not
      counted as anti-Hebbian); ``oracle_sign_file``: the sign of ``oracle_eta`` (the first
      maximal row in file order, the random-RNN T4a rule);
    * the eta != 0 oracle (can be negative): ``plastic_oracle_gain``,
      ``plastic_oracle_eta``, ``plastic_oracle_decay``, ``plastic_oracle_baseline``;
    * split half (NaN on imported data, which has no per-episode lists): ``cv_eta``,
      ``cv_decay`` (the best point on the odd-numbered episodes), ``cv_gain`` (the
      even-numbered episodes' gain there) and ``cv_best_even`` (max over points of the
      even-half gain).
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
    # eta = 0 attains the maximum: the T18 sign is 0 whatever the file order
    top = p.groupby(UNIT, observed=True)["gain"].transform("max")
    zero_top = p[(p["eta"] == 0) & (p["gain"] == top)][UNIT].drop_duplicates()
    out = out.merge(zero_top.assign(_zero_top=True), on=UNIT, how="left")
    out["oracle_sign_file"] = np.sign(out["oracle_eta"]).astype(np.int64)
    out["oracle_sign"] = np.where(
        out.pop("_zero_top").eq(True).to_numpy(), 0, out["oracle_sign_file"]
    ).astype(np.int64)
    plastic = _first_max(p[p["eta"] != 0], UNIT, "gain")[
        [*UNIT, "gain", "eta", "decay", "baseline"]
    ]
    plastic = plastic.rename(
        columns={
            "gain": "plastic_oracle_gain",
            "eta": "plastic_oracle_eta",
            "decay": "plastic_oracle_decay",
            "baseline": "plastic_oracle_baseline",
        }
    )
    cv = _first_max(p, UNIT, "gain_odd")[[*UNIT, "eta", "decay", "gain_even"]]
    cv = cv.rename(columns={"eta": "cv_eta", "decay": "cv_decay", "gain_even": "cv_gain"})
    per = p.groupby(UNIT, observed=True).agg(
        n_points=("gain", "size"), cv_best_even=("gain_even", "max")
    )
    out = (
        out.merge(per.reset_index(), on=UNIT)
        .merge(plastic, on=UNIT, how="left")
        .merge(cv, on=UNIT, how="left")
    )
    out.insert(len(UNIT) + 5, "n_points", out.pop("n_points"))
    return _stratum_order(out, [*GROUP, "network_id"])


def _networks(frame, networks):
    return network_table(frame) if networks is None else networks
