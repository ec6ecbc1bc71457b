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
(tested). On a synthetic 50,000-network x 75-point sweep of per-row means: ``prepare`` ~8 s,
``analyze`` with the defaults (10,000 resamples for the published oracle CIs, 1,000 for
the network-cluster d CI; the row bootstrap of d is skipped above 60,000 rows) ~31 s
including the figures, 2.4 GB peak.

Definitions
-----------
Every statistic follows ``/work/shared/spec/STATISTICS.md`` (the rules the published
numbers were computed with, re-derived from the authors' files); the functions' docstrings
name the section. The conventions:

* **gain** D of a row: ``mean(rewards) - mean(baseline_rewards)`` (the paper's delta-r;
  on an imported published sweep the published delta). Rows whose gain is not finite (a
  network that was not evaluated) are dropped by :func:`prepare`. Phase gains: reward
  earned before / from the switch step, plastic minus frozen.
* **condition**: the (variant, switch step, protocol) a row was run under, as a label
  (``static``; ``heavy_pole_s200``; ``gravity_2x_s200_off_on``; ...). Every per-stratum
  table is per (condition, stratum), so a sweep holding several variants or switch steps
  is analysed condition by condition. A *network* is a (condition, network_id) pair. The
  stratum is the sweep's ``stratum`` column (the pool stratum), except in the transition
  matrices (the stratum of the row's own baseline).
* **ties**: a per-network arg-max takes the first maximal row in the sweep's file order
  (the published ``idxmax``); a per-stratum cell arg-max the first in ascending (eta,
  decay) order.
* **oracle** O(n): max over all grid points, eta = 0 included; *improved*: O(n) > 0;
  oracle eta sign: 0 when an eta = 0 point attains the maximum (T18).
* **best fixed point** c*(s), **regret** 1 - mean D(c*) / mean O ("---", NaN, when mean O
  <= 0); the report prints the best eta / lambda as "---" when c* is an eta = 0 point or
  its mean gain is <= 0.
* **harm**: eta != 0 rows with delta fitness D / 500 < -0.01 (severe < -0.05); normalised
  harm: the worst eta != 0 cell's mean delta fitness.
* **Cohen's d** over rows (eta < 0 vs eta > 0), pooled sample SD, Welch p, row bootstrap
  CI (plus a network-cluster CI as an extra column).
* **Kruskal-Wallis** epsilon^2 = H / (N - 1) over the eta != 0 rows, by eta and by decay.
* **capture**: mean over networks of gain / own headroom at the oracle row.
* **split-half cross-validation**: episodes are numbered from 1; the *odd-numbered* ones
  (list indices 0, 2, 4, ...) choose, the *even-numbered* ones score; "advantage kept" =
  sum of the even-half gains at the odd-half choices / sum of the even-half maxima over
  networks with O > 0 (the project's rule; the published script is unknown).
* **non-stationary** tables (disruption, best eta per lambda, plasticity activity,
  phase-2 % helped, dw / improvement rho, phase-1 cost), adaptation premium, OFF->ON
  retention, dose-response and competence: :mod:`runs.analysis.nonstationary` and
  :mod:`runs.analysis.across_sweeps`.
* **unsolved fraction** (Acrobot): an episode of length L < ``max_steps`` was solved at
  step L, one of length ``max_steps`` never; at step t (0..max_steps) the unsolved
  fraction is the share of episodes not solved at any step <= t. Curves for the baseline
  episodes and for each network's oracle point's episodes, pooled over the stratum.

Published data: :func:`runs.analysis.importing.import_sweep` (``morphoplast sweep
import=FILE``) writes a published sweep file as a sweep dataset of per-row means; the
statistics that need per-episode lists are unavailable on it.

The modules, each readable on its own
-------------------------------------
* ``preparing``: the prepared frame (:func:`prepare`, :func:`load_sweep`), the condition
  label, and the grouping / tie-breaking helpers every statistic uses;
* ``per_network``: :func:`network_table` (the oracle point and split-half choice per
  network);
* ``per_stratum``: the per-(condition, stratum) statistics and :func:`stratum_table`;
* ``nonstationary``: the per-condition statistics of a sweep with a physics switch;
* ``across_sweeps``: adaptation premium, weight-change ratio, OFF->ON retention,
  dose-response, competence and the unsolved-fraction curves;
* ``importing``: published sweep files into sweep datasets;
* ``report``: the driver :func:`analyze` and :func:`markdown_table`;
* ``figures``: the matplotlib figures (imported by :func:`analyze` when it draws them,
  not here).
"""

from __future__ import annotations

from . import nonstationary
from .across_sweeps import (
    adaptation_premium,
    always_on_oracle,
    competence_rates,
    dose_response,
    exact_spearman_p,
    off_on_retention,
    unsolved_fraction,
    weight_change_ratio,
)
from .importing import MEANS_SCHEMA, import_sweep, read_published
from .per_network import network_table
from .per_stratum import (
    best_fixed,
    capture,
    capture_gain,
    cohens_d,
    harm,
    kruskal_table,
    oracle_ci,
    oracle_eta_distribution,
    oracle_summary,
    point_gains,
    regret,
    split_half,
    stratum_of,
    stratum_table,
    transitions,
)
from .preparing import (
    GROUP,
    MEANS_COLUMNS,
    PREPARED,
    SWEEP_COLUMNS,
    UNIT,
    _matrix,
    condition_label,
    is_prepared,
    load_sweep,
    prepare,
)
from .report import (
    CAPTURE_COLUMNS,
    CV_COLUMNS,
    D_COLUMNS,
    ETA_COLUMNS,
    HARM_COLUMNS,
    HEADLINE,
    ROLES,
    STRATUM_COLUMNS,
    TASK_STATS,
    analyze,
    markdown_table,
    transition_markdown,
)

__all__ = [
    "CAPTURE_COLUMNS",
    "CV_COLUMNS",
    "D_COLUMNS",
    "ETA_COLUMNS",
    "GROUP",
    "HARM_COLUMNS",
    "HEADLINE",
    "MEANS_COLUMNS",
    "MEANS_SCHEMA",
    "PREPARED",
    "ROLES",
    "STRATUM_COLUMNS",
    "SWEEP_COLUMNS",
    "TASK_STATS",
    "UNIT",
    "_matrix",  # private, but the tests check it directly
    "adaptation_premium",
    "always_on_oracle",
    "analyze",
    "best_fixed",
    "capture",
    "capture_gain",
    "cohens_d",
    "competence_rates",
    "condition_label",
    "dose_response",
    "exact_spearman_p",
    "harm",
    "import_sweep",
    "is_prepared",
    "kruskal_table",
    "load_sweep",
    "markdown_table",
    "network_table",
    "nonstationary",
    "off_on_retention",
    "oracle_ci",
    "oracle_eta_distribution",
    "oracle_summary",
    "point_gains",
    "prepare",
    "read_published",
    "regret",
    "split_half",
    "stratum_of",
    "stratum_table",
    "transition_markdown",
    "transitions",
    "unsolved_fraction",
    "weight_change_ratio",
]
