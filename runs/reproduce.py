"""``morphoplast reproduce scale=smoke|tenth|full``: the paper's programme in one command.

Runs, in order and resumably, the pools (CartPole, Acrobot, random-RNN control), every
sweep of spec section 6, the three GA campaigns, the analyses, and writes one report with
each of the paper's numbers beside the published value and the difference
(:mod:`.reproduce_report`). Every step is the project's own command (``pool``, ``sweep``,
``campaign``, ``analyze``) with the scale's overrides, so each resumes as that command
does: killed at any moment, the same ``reproduce`` continues where it stopped. Before
starting it prints each step's projected core-hours (from the benchmark rates below) and
asks for ``confirm=true`` when the total is above an hour. A programme that long first
builds the kernels ahead of time (``morphoplast compile``, a minute or two once per source
version and CPU; ``compile=auto|true|false``): the built kernels give the same bits and
ran the evaluations 2-12% faster than numba's JIT on the development machine.

Scales (published sizes: CartPole pool 50,000 valid networks, Acrobot 5,000 genomes,
control 5 RNNs per non-weak network, 30 GA runs per condition):

========  ==============  =======  =======  ===============  ==============================
scale     CartPole pool   Acrobot  control  sweeps           campaigns (per condition)
========  ==============  =======  =======  ===============  ==============================
smoke     300 valid       200      1 / net  capped samples   2 runs, population 10, 3 gens
tenth     5,000 valid     500      2 / net  whole pools      3 runs, full size
full      50,000 valid    5,000    5 / net  whole pools      30 runs, full size
========  ==============  =======  =======  ===============  ==============================
"""

from __future__ import annotations

import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from omegaconf import DictConfig

from .cli import compose
from .errors import UsageError

# Per-core costs measured by the benchmarks on the 2-core development machine (December
# 20, 2026, an AMD EPYC of the Zen 5 generation; benchmarks/bench_sweep.py and
# bench_development.py), rounded up: seconds per unit. Re-measure on another machine and
# pass ``rates.<name>=...``.
DEFAULT_RATES = {
    "cartpole_seed": 0.003,  # pool: develop one sampled genome (+ baseline when valid)
    "acrobot_seed": 0.030,
    "cartpole_point_pool": 1 / 650,  # one network x grid point (20 episodes), pool mix
    "cartpole_point_control": 1 / 800,  # the same for the random-RNN control (mostly weak)
    "cartpole_point_nonweak": 1 / 60,  # the same for non-weak networks (longer episodes)
    "acrobot_point": 1 / 25,  # the 22- and 248-point grids, static and non-stationary
    # (rewards only, as the Acrobot studies run: weight_changes false)
    "cartpole_ga_run": 20.0,  # one 50 x 201 GA run, core-seconds (conditions A, B, C)
    "acrobot_ga_run": 80.0,
}
# published non-weak networks per CartPole valid network / per Acrobot sampled genome
NONWEAK_FRACTION = {"cartpole": 2_362 / 50_000, "acrobot": 513 / 5_000}
VALID_FRACTION = 50_000 / 194_821  # published pool: valid networks per sampled seed


@dataclass(frozen=True)
class Scale:
    cartpole_valid: int
    acrobot_seeds: int
    control_per_network: int
    campaign_seeds: int
    population: int | None = None  # None: the paper's (50)
    generations: int | None = None  # None: the paper's (200)
    sweep_caps: dict[str, dict[str, Any]] = field(default_factory=dict)  # study -> filter


SMOKE_CAPS = {
    "primary": {"limit": 100},
    "extended": {"weak_sample": 20, "per_stratum": 10},
    "control": {"limit": 60},
    "acrobot_static": {"limit": 4},
    "acrobot_nonstationary": {"limit": 4},
    "acrobot_extended_static": {"limit": 1},
    "acrobot_extended_nonstationary": {"limit": 1},
}
SCALES = {
    "smoke": Scale(300, 200, 1, 2, population=10, generations=3, sweep_caps=SMOKE_CAPS),
    "tenth": Scale(5_000, 500, 2, 3, sweep_caps={"extended": {"weak_sample": 50}}),
    "full": Scale(50_000, 5_000, 5, 30),
}

CARTPOLE_STUDIES = (
    "primary",
    "extended",
    "static_22",
    "nonstationary_heavy_pole",
    "nonstationary_gravity_2x",
    "off_on_heavy_pole",
    "off_on_gravity_2x",
    "dose_response",
)
ACROBOT_STUDIES = (
    "acrobot_static",
    "acrobot_nonstationary",
    "acrobot_extended_static",
    "acrobot_extended_nonstationary",
)
CAMPAIGNS = ("cartpole", "acrobot", "acrobot_ns")


@dataclass
class Step:
    """One command of the programme, with its overrides and projected core-seconds."""

    name: str
    command: str
    overrides: list[str]
    core_seconds: float


def _points(study: str) -> int:
    from .sweep import sweep_spec

    spec = sweep_spec(compose("sweep", [f"study={study}"]))
    return len(spec.points()) * len(spec.switch_steps)


def _sweep_networks(study: str, task: str, pool_size: int, caps: dict) -> float:
    """How many networks a study's filter keeps from a pool of ``pool_size`` (estimate)."""
    cfg = compose("sweep", [f"study={study}"])
    nonweak = NONWEAK_FRACTION[task] * pool_size
    n = pool_size if cfg.filter.strata is None else nonweak
    if cfg.filter.strata is not None:
        n += caps.get("weak_sample", cfg.filter.weak_sample or 0)
    if "per_stratum" in caps:
        n = min(n, 5 * caps["per_stratum"])
    if "limit" in caps:
        n = min(n, caps["limit"])
    return n


def plan(scale_name: str, out: Path, uri: str, rates: dict[str, float]) -> list[Step]:
    """The programme at ``scale_name``, as command steps (out: the root of its outputs)."""
    scale = SCALES[scale_name]
    pools = out / "pools"
    common = [f"tracking_uri={uri}"]
    cartpole_seeds = scale.cartpole_valid / VALID_FRACTION
    n_control = scale.control_per_network * NONWEAK_FRACTION["cartpole"] * scale.cartpole_valid
    steps = [
        Step(
            "pool cartpole",
            "pool",
            ["task=cartpole", f"n_valid={scale.cartpole_valid}", f"out={pools / 'cartpole'}"],
            cartpole_seeds * rates["cartpole_seed"],
        ),
        Step(
            "pool acrobot",
            "pool",
            ["task=acrobot", f"n_seeds={scale.acrobot_seeds}", f"out={pools / 'acrobot'}"],
            scale.acrobot_seeds * rates["acrobot_seed"],
        ),
        Step(
            "pool control",
            "pool",
            [
                "control.enabled=true",
                f"control.source_pool={pools / 'cartpole'}",
                f"control.per_network={scale.control_per_network}",
                f"out={pools / 'control'}",
            ],
            n_control * rates["cartpole_seed"],
        ),
    ]
    studies = [(s, "cartpole") for s in CARTPOLE_STUDIES] + [
        (s, "acrobot") for s in ACROBOT_STUDIES
    ]
    studies.append(("control", "cartpole"))
    for study, task in studies:
        caps = scale.sweep_caps.get(study, {})
        pool = pools / ("control" if study == "control" else task)
        if study == "control":
            size = n_control
        else:  # CartPole: valid networks; Acrobot: sampled seeds (see NONWEAK_FRACTION)
            size = scale.cartpole_valid if task == "cartpole" else scale.acrobot_seeds
        networks = _sweep_networks(study, task, size, caps)
        if task == "acrobot":
            rate = rates["acrobot_point"]
        elif study == "control":
            rate = rates["cartpole_point_control"]
        elif study == "primary":
            rate = rates["cartpole_point_pool"]
        else:
            rate = rates["cartpole_point_nonweak"]
        overrides = [
            f"study={study}",
            f"pool={pool}",
            f"out={out / 'sweeps' / study}",
            "analyze=false",
            *(f"filter.{k}={v}" for k, v in caps.items()),
            *common,
        ]
        steps.append(Step(f"sweep {study}", "sweep", overrides, networks * _points(study) * rate))
    for campaign in CAMPAIGNS:
        seeds = f"seeds=[{','.join(str(1000 + i) for i in range(scale.campaign_seeds))}]"
        ga = []
        if scale.population:
            ga.append(f"ga.population={scale.population}")
        if scale.generations is not None:
            ga.append(f"ga.generations={scale.generations}")
        size = ((scale.population or 50) / 50) * ((scale.generations or 200) + 1) / 201
        run_cost = rates["cartpole_ga_run" if campaign == "cartpole" else "acrobot_ga_run"]
        steps.append(
            Step(
                f"campaign {campaign}",
                "campaign",
                [
                    f"campaign={campaign}",
                    f"name=reproduce_{scale_name}_{campaign}",
                    seeds,
                    *ga,
                    f"out={out / 'campaigns' / campaign}",
                    *common,
                ],
                3 * scale.campaign_seeds * size * run_cost,
            )
        )
    return steps


def _run_step(step: Step, executor_overrides: list[str]) -> None:
    import importlib

    from .cli import COMMANDS

    module, function, _ = COMMANDS[step.command]
    cfg = compose(step.command, [*step.overrides, *executor_overrides])
    getattr(importlib.import_module(f"morphoplast.runs.{module}"), function)(cfg)


def builds_first(setting: Any, core_hours: float) -> bool:
    """Whether ``reproduce`` builds the kernels before its steps (``compile=``)."""
    if setting == "auto":  # when the programme is long enough to pay for the build
        return core_hours > 1.0
    if isinstance(setting, bool):
        return setting
    raise UsageError(f"compile must be auto, true or false, got {setting!r}")


def build_kernels() -> None:
    """``morphoplast compile`` unless this source version's build for this CPU is there; a
    build that fails says why, and the steps run on numba's JIT."""
    from .. import _jit
    from .compile import compile_command

    if os.environ.get(_jit.DISABLE_ENV) == "0":
        print(f"kernels: {_jit.DISABLE_ENV}=0, numba's JIT runs them")
    elif _jit.aot_table():
        print(f"kernels: built ahead of time in {_jit.aot_dir()}")
    else:
        compile_command(compose("compile", []))


def reproduce_command(cfg: DictConfig) -> int:
    if cfg.scale not in SCALES:
        raise UsageError(f"unknown scale {cfg.scale!r}; choose from {', '.join(SCALES)}")
    rates = DEFAULT_RATES | {k: float(v) for k, v in (cfg.rates or {}).items()}
    unknown = sorted(set(rates) - set(DEFAULT_RATES))
    if unknown:
        raise UsageError(f"unknown rate(s) {unknown}; known: {sorted(DEFAULT_RATES)}")
    out = Path(cfg.out)
    steps = plan(cfg.scale, out, cfg.tracking_uri, rates)
    total = sum(s.core_seconds for s in steps) / 3600
    build = builds_first(cfg.compile, total)
    print(f"morphoplast reproduce scale={cfg.scale}: {len(steps)} steps, outputs in {out}")
    for step in steps:
        print(f"  {step.name:<40} {step.core_seconds / 3600:8.2f} core-hours (projected)")
    cores = os.cpu_count() or 1
    print(f"  {'total':<40} {total:8.2f} core-hours, about {total / cores:.1f} h on {cores} cores")
    if total > 1.0 and not cfg.confirm:
        raise UsageError(
            f"scale={cfg.scale} is projected at {total:.1f} core-hours; "
            "run again with confirm=true to start"
        )
    if build:
        build_kernels()
    executor = [f"executor={cfg.executor}"]
    for i, step in enumerate(steps, 1):
        print(f"[{i}/{len(steps)}] {step.name}", flush=True)
        _run_step(step, executor)
    from .reproduce_report import write_report

    report = write_report(cfg.scale, out, cfg.tracking_uri, n_boot=cfg.n_boot)
    print(f"report: {report}")
    return 0
