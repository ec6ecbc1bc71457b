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

The modules, each readable on its own
-------------------------------------
* ``preparing``: the prepared frame (:func:`prepare`, :func:`load_sweep`), the condition
  label, and the grouping / tie-breaking helpers every statistic uses;
* ``per_network``: :func:`network_table` (the oracle point and split-half choice per
  network);
* ``per_stratum``: the per-(condition, stratum) statistics and :func:`stratum_table`;
* ``across_sweeps``: adaptation premium, weight-change ratio, OFF->ON retention,
  dose-response, competence and the unsolved-fraction curves;
* ``report``: the driver :func:`analyze` and :func:`markdown_table`;
* ``figures``: the matplotlib figures (imported by :func:`analyze` when it draws them,
  not here).
"""

from __future__ import annotations

from .across_sweeps import (
    adaptation_premium,
    competence_rates,
    dose_response,
    off_on_retention,
    unsolved_fraction,
    weight_change_ratio,
)
from .per_network import network_table
from .per_stratum import (
    best_fixed,
    capture,
    cohens_d,
    harm,
    kruskal_table,
    oracle_eta_distribution,
    oracle_summary,
    point_gains,
    regret,
    split_half,
    stratum_table,
    transitions,
)
from .preparing import (
    GROUP,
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
    CV_COLUMNS,
    D_COLUMNS,
    ETA_COLUMNS,
    HARM_COLUMNS,
    HEADLINE,
    ROLES,
    STRATUM_COLUMNS,
    analyze,
    markdown_table,
)

__all__ = [
    "CV_COLUMNS",
    "D_COLUMNS",
    "ETA_COLUMNS",
    "GROUP",
    "HARM_COLUMNS",
    "HEADLINE",
    "PREPARED",
    "ROLES",
    "STRATUM_COLUMNS",
    "SWEEP_COLUMNS",
    "UNIT",
    "_matrix",  # private, but the tests check it directly
    "adaptation_premium",
    "analyze",
    "best_fixed",
    "capture",
    "cohens_d",
    "competence_rates",
    "condition_label",
    "dose_response",
    "harm",
    "is_prepared",
    "kruskal_table",
    "load_sweep",
    "markdown_table",
    "network_table",
    "off_on_retention",
    "oracle_eta_distribution",
    "oracle_summary",
    "point_gains",
    "prepare",
    "regret",
    "split_half",
    "stratum_table",
    "transitions",
    "unsolved_fraction",
    "weight_change_ratio",
]
