"""Per-network results: each network's oracle point and split-half choice
(:func:`network_table`), computed once and passed to the per-stratum and cross-sweep
statistics through their ``networks=`` arguments."""

from __future__ import annotations

import pandas as pd

from .preparing import GROUP, UNIT, _first_max, _stratum_order, prepare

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
