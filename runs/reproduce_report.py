"""The report of ``morphoplast reproduce``: every number of the paper, ours beside the
published one (values from STATISTICS.md and the paper, which names its sources).

The sweeps are analysed in the groups the paper combines them in (``ANALYSES``), each with
``analyze``'s own tables, report and figures under ``<out>/analysis/<group>/``; the
campaigns with ``compare``. Then ``report.md`` lists, section by section, statistic /
stratum / ours / published / difference. At reduced scales the numbers differ by design
(fewer networks, capped samples, short GA runs): the table says how far, not whether
the code is right (the golden tests do that).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd

from .analyze import analyze_sweeps
from .compare import compare_campaign, final_fitness_tests, load_campaign, sign_test
from .errors import UsageError

S = ("weak", "low_mid", "high_mid", "near_perfect", "perfect")
LOW_TO_TOP = S[1:]


@dataclass(frozen=True)
class Analysis:
    sweeps: tuple[str, ...]
    roles: dict | None = None
    pools: dict | None = None  # role -> pool name under <out>/pools


ANALYSES = {
    "primary": Analysis(("primary",)),
    "extended": Analysis(("extended",)),
    "nonstationary": Analysis(
        (
            "extended",
            "nonstationary_heavy_pole",
            "nonstationary_gravity_2x",
            "off_on_heavy_pole",
            "off_on_gravity_2x",
        ),
        roles={
            "static": "extended",
            "nonstationary": ["nonstationary_heavy_pole", "nonstationary_gravity_2x"],
            "off_on": ["off_on_heavy_pole", "off_on_gravity_2x"],
            "always": ["nonstationary_heavy_pole", "nonstationary_gravity_2x"],
        },
    ),
    "dose_response": Analysis(("dose_response",), roles={"dose_response": "dose_response"}),
    "acrobot": Analysis(
        (
            "acrobot_static",
            "acrobot_nonstationary",
            "acrobot_extended_static",
            "acrobot_extended_nonstationary",
        )
    ),
    "control": Analysis(("control",), pools={"developmental": "cartpole", "random": "control"}),
}


@dataclass(frozen=True)
class Published:
    """One published number: where ours is (analysis group, table, row filter, column)."""

    section: str
    statistic: str
    group: str
    table: str
    where: dict
    column: str
    value: float
    scale: float = 1.0  # ours x scale is compared (e.g. 100 for a percentage)


def _strata(section, statistic, group, sweep, column, values, strata=LOW_TO_TOP, scale=1.0):
    return [
        Published(section, statistic, group, "strata", {"sweep": sweep, "stratum": s}, column, v,
                  scale)
        for s, v in zip(strata, values, strict=True)
        if v is not None
    ]  # fmt: skip


PUBLISHED: list[Published] = [
    # Table 1 and section 3 (primary 75-point grid): STATISTICS.md 1, 2, 5
    *_strata("Table 1 (primary)", "oracle gain", "primary", "primary", "oracle_gain",
             (35.738, 60.627, 22.541, 7.659)),
    *_strata("Table 1 (primary)", "% improved", "primary", "primary", "frac_improved",
             (50.20, 92.58, 84.31, 19.64), scale=100),
    *_strata("Table 1 (primary)", "regret %", "primary", "primary", "regret",
             (59, 52, 86, 89, 100), strata=S, scale=100),
    *_strata("Table 1 (primary)", "capture", "primary", "primary", "capture",
             (0.1688, 0.6400, 0.5644, 0.1161)),
    # extended 248-point grid
    *_strata("Extended grid", "oracle gain", "extended", "extended", "oracle_gain",
             (73.440, 86.331, 35.753, 13.839)),
    *_strata("Extended grid", "% improved", "extended", "extended", "frac_improved",
             (57.00, 99.22, 98.04, 22.89), scale=100),
    *_strata("Extended grid", "regret %", "extended", "extended", "regret",
             (56.0, 59.9, 85.0, 93.0, 100.0), strata=S, scale=100),
    *_strata("Extended grid", "harm rate %", "extended", "extended", "harm_rate",
             (1.8, 26.1, 54.2, 57.6, 36.9), strata=S, scale=100),
    *_strata("Extended grid", "capture", "extended", "extended", "capture",
             (0.3318, 0.8653, 0.7839, 0.1702)),
    *_strata("Extended grid", "Cohen's d (anti - Hebbian)", "extended", "extended",
             "cohens_d", (-0.139, 0.529, 0.641, 0.563, -0.068), strata=S),
    *_strata("Extended grid", "split-half advantage kept %", "extended", "extended",
             "cv_transfer", (91.8, 83.2, 74.2, None), scale=100),
    # Acrobot (Table 2; STATISTICS.md 1, 3)
    *_strata("Acrobot (Table 2)", "Cohen's d, static 22 points", "acrobot", "acrobot_static",
             "cohens_d", (0.4752, 0.3145, 0.1522, 0.0944)),
    *_strata("Acrobot (Table 2)", "% improved, extended static", "acrobot",
             "acrobot_extended_static", "frac_improved", (95.8, 93.2, 93.6, 96.6), scale=100),
    # random-RNN control (STATISTICS.md 2, 3)
    *_strata("Random-RNN control", "regret %", "control", "control", "regret",
             (None, 40.5, 13.6, None), scale=100),
    *_strata("Random-RNN control", "Cohen's d", "control", "control", "cohens_d",
             (1.789, 1.668, None, None)),
]  # fmt: skip
PUBLISHED += [
    Published(section, f"phase-2 % helped, {label}", group, "phase2_helped",
              {"sweep": sweep, "stratum": s}, "frac_helped", v, 100)
    for section, label, group, sweep, values in (
        ("Non-stationary", "heavy pole", "nonstationary", "nonstationary_heavy_pole",
         {"high_mid": 87.9}),
        ("Non-stationary", "gravity x2", "nonstationary", "nonstationary_gravity_2x",
         {"high_mid": 89.8}),
        ("Acrobot (Table 2)", "extended non-stationary", "acrobot",
         "acrobot_extended_nonstationary",
         dict(zip(LOW_TO_TOP, (88.7, 95.9, 86.8, 95.4), strict=True))),
    )
    for s, v in values.items()
]  # fmt: skip
for variant, values in (
    ("gravity_2x", (-29.04, 8.76, 18.68, 8.55)),
    ("heavy_pole", (-20.15, -5.18, -0.02, -2.81)),
):
    PUBLISHED += [
        Published(
            "Non-stationary",
            f"adaptation premium, {variant}",
            "nonstationary",
            "adaptation_premium",
            {"stratum": s, "variant": variant},
            "premium_mean",
            v,
        )
        for s, v in zip(LOW_TO_TOP, values, strict=True)
    ]
for variant, value in (("heavy_pole", 0.693), ("gravity_2x", 0.656)):
    PUBLISHED.append(
        Published(
            "OFF->ON",
            f"retention, {variant}",
            "nonstationary",
            "off_on_retention",
            {"stratum": "high_mid", "variant": variant},
            "retention",
            value,
        )
    )
PUBLISHED += [
    Published("Dose-response", "Spearman rho", "dose_response", "dose_response_spearman",
              {"stratum": s}, "rho", 1.0)
    for s in LOW_TO_TOP
]  # fmt: skip
PUBLISHED += [
    Published("Random-RNN control", "competent %", "control", "competence", {"pool": pool},
              "competent_fraction", v, 100)
    for pool, v in (("random", 0.561), ("developmental", 4.724))
]  # fmt: skip

# Co-evolution (STATISTICS.md 14): per campaign, condition-C final eta (median, number
# negative, sign-test p) and final-fitness tests {(a, b): (p, Bonferroni p, Cohen's d)}
PUBLISHED_SIGN = {"cartpole": (-0.1173, 21, 0.0428), "acrobot": (-0.00447, 18, 0.3616)}
PUBLISHED_FITNESS = {
    "cartpole": {("A", "B"): (1.0, 1.0, None), ("A", "C"): (1.0, 1.0, None)},
    "acrobot_ns": {("A", "C"): (0.0332, 0.0997, 0.603)},
}


def _lookup(tables: dict, p: Published) -> float | None:
    table = tables.get((p.group, p.table))
    if table is None:
        return None
    rows = table
    for k, v in p.where.items():
        if k in rows.columns:
            rows = rows[rows[k].astype(str).str.contains(str(v), regex=False)]
    if rows.empty or p.column not in rows.columns:
        return None
    value = pd.to_numeric(rows[p.column].iloc[0], errors="coerce")
    return None if pd.isna(value) else float(value) * p.scale


def run_analyses(out: Path, uri: str, n_boot: int) -> dict[tuple[str, str], pd.DataFrame]:
    """Analyse every group whose sweeps exist; {(group, table): frame}."""
    tables = {}
    for group, a in ANALYSES.items():
        dirs = {s: out / "sweeps" / s for s in a.sweeps}
        if not all((d / "_manifest.json").is_file() for d in dirs.values()):
            continue
        where = out / "analysis" / group
        pools = {r: out / "pools" / name for r, name in (a.pools or {}).items()}
        analyze_sweeps(dirs, where, uri, "reproduce", roles=a.roles, pools=pools, n_boot=n_boot)
        for csv in (where / "tables").glob("*.csv"):
            tables[group, csv.stem] = pd.read_csv(csv)
    return tables


def campaign_rows(out: Path, uri: str, scale: str) -> list[dict]:
    """The co-evolution numbers of each campaign (its ``compare`` report is written too),
    beside the published ones."""
    rows = []

    def row(statistic, ours, published):
        rows.append(dict(section="Co-evolution", statistic=statistic, stratum="", ours=ours,
                         published=published))  # fmt: skip

    for campaign in ("cartpole", "acrobot", "acrobot_ns"):
        experiment = f"reproduce_{scale}_{campaign}"
        try:
            table, _ = load_campaign(uri, experiment)
        except UsageError:  # not run (yet) at this scale
            continue
        compare_campaign(uri, experiment, out / "campaigns" / campaign / "compare")
        if campaign in PUBLISHED_SIGN:
            median, negative, p = PUBLISHED_SIGN[campaign]
            test = sign_test(table[table.condition == "C"]["best_eta"].to_numpy())
            row(f"{campaign}: condition-C final eta, median", test["median_eta"], median)
            row(f"{campaign}: runs with eta < 0", test["negative"], negative)
            row(f"{campaign}: sign test p", test["p"], p)
        tests = final_fitness_tests(table).set_index(["a", "b"])
        for pair, published in PUBLISHED_FITNESS.get(campaign, {}).items():
            if pair not in tests.index:
                continue
            name = f"{campaign}: final fitness {pair[0]} vs {pair[1]}"
            for label, column, value in zip(
                ("MW p", "Bonferroni p", "Cohen's d"), ("p", "p_bonferroni", "cohens_d"),
                published, strict=True
            ):  # fmt: skip
                if value is not None:
                    row(f"{name}, {label}", float(tests.loc[pair, column]), value)
    return rows


def _fmt(v) -> str:
    if v is None or (isinstance(v, float) and not np.isfinite(v)):
        return "---"
    return f"{v:.4g}"


def sweep_rows(tables: dict[tuple[str, str], pd.DataFrame]) -> list[dict]:
    """Every :data:`PUBLISHED` number with ours from the analysis ``tables`` (None where
    this scale has no value)."""
    return [
        dict(section=p.section, statistic=p.statistic,
             stratum=p.where.get("stratum", p.where.get("pool", "")),
             ours=_lookup(tables, p), published=p.value)
        for p in PUBLISHED
    ]  # fmt: skip


def write_report(scale: str, out: Path, uri: str, n_boot: int = 10_000) -> Path:
    rows = sweep_rows(run_analyses(out, uri, n_boot)) + campaign_rows(out, uri, scale)
    frame = pd.DataFrame(rows)
    frame["difference"] = [
        None if o is None or pd.isna(o) else o - p
        for o, p in zip(frame.ours, frame.published, strict=True)
    ]
    frame.to_csv(out / "reproduction.csv", index=False)
    lines = [
        f"# The paper at scale `{scale}`: ours beside the published values",
        "",
        f"Outputs under `{out}`; each group's own analysis report is "
        "`analysis/<group>/report.md`, each campaign's `campaigns/<name>/compare/report.md`. "
        "'---': not computed at this scale (e.g. no network of that stratum). At reduced "
        "scales differences are expected (fewer networks, capped samples, short GA runs).",
        "",
    ]
    for section, part in frame.groupby("section", sort=False):
        lines += [f"## {section}", "", "| statistic | stratum | ours | published | difference |",
                  "|---|---|---|---|---|"]  # fmt: skip
        for r in part.itertuples():
            lines.append(
                f"| {r.statistic} | {r.stratum} | {_fmt(r.ours)} | {_fmt(r.published)} "
                f"| {_fmt(r.difference)} |"
            )
        lines.append("")
    figures = sorted((out / "analysis").glob("*/figures/*.png"))
    if figures:
        lines += ["## Figures", ""]
        lines += [f"![{f.stem}]({f.relative_to(out)})" for f in figures]
    report = out / "report.md"
    report.write_text("\n".join(lines) + "\n")
    return report
