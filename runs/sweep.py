"""``morphoplast sweep study=NAME``: a pool's networks over a plasticity grid.

A sweep is the evaluator run on a "population" of (network, eta, lambda) points: for every
network of the filtered pool, every switch step and every grid point, the episodes on the
sweep's seeds, plus the frozen baseline on the same seeds and physics. Rows stream to a
Parquet dataset in parts of ``chunk`` networks (memory stays bounded whatever the pool
size); a rerun after a kill resumes with no lost or duplicated rows. When done the
sweep is analysed (``morphoplast analyze``) and logged to MLflow.

``morphoplast sweep import=FILE`` evaluates nothing: it reads a published sweep file (the
authors' non-stationary / static parquet or random-RNN JSON Lines layout, see
:mod:`runs.analysis.importing`) into a sweep dataset of per-row means, named
``import_name`` (default: the file's stem) under ``outputs/sweeps/`` unless ``out=`` is
given, and analyses it like any sweep.
"""

from __future__ import annotations

import time
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
from omegaconf import DictConfig, OmegaConf

from ..envs.physics import resolve_variant
from ..envs.tasks import STRATA, task_spec
from ..evaluation.evaluator import Episodes, Points, backend_identity, check_backend, evaluate
from ..evo.executors import make_executor
from ..plasticity.rules import PROTOCOLS, get_rule
from .errors import UsageError
from .parts import PartWriter, read_manifest, read_parts
from .pool import _run_chunks, network_of
from .schema import sweep_schema


@dataclass(frozen=True)
class SweepSpec:
    """What a sweep computes (its identity: the fingerprint of its manifest)."""

    task: str
    etas: tuple[float, ...]
    decays: tuple[float, ...]
    seeds: tuple[int, ...]
    variant: str | None
    switch_steps: tuple[int | None, ...]
    protocol: str
    rule: str
    params: tuple[tuple[str, tuple[float, ...]], ...] = ()  # the rule's named grid axes
    # False: rewards and lengths only, the |delta w| columns NaN (``evaluate``'s
    # weight_changes; the same episodes, the kernels running only what reaches an output)
    weight_changes: bool = True
    # the evaluator's backend: "compiled" (the reference's bits) or the opt-in "fast" (not
    # the reference's bits, see evaluation.controller.fast); part of the sweep's identity
    backend: str = "compiled"

    def __post_init__(self) -> None:
        task_spec(self.task)
        get_rule(self.rule)
        if self.protocol not in PROTOCOLS:
            raise ValueError(f"unknown protocol {self.protocol!r}; known: {sorted(PROTOCOLS)}")
        for name, values in (("grid.eta", self.etas), ("grid.decay", self.decays)):
            if not values:
                raise ValueError(f"{name} must list at least one value")
            if not all(isinstance(v, int | float) and np.isfinite(v) for v in values):
                raise ValueError(f"{name} must be finite numbers, got {list(values)}")
            if len(set(values)) != len(values):
                raise ValueError(f"{name} repeats a value: {list(values)}")
        if any(d < 0 or d > 1 for d in self.decays):
            raise ValueError(f"grid.decay values must lie in [0, 1], got {list(self.decays)}")
        if not self.seeds:
            raise ValueError("seeds must list at least one reset seed")
        if not isinstance(self.weight_changes, bool):
            raise ValueError(f"weight_changes must be true or false, got {self.weight_changes!r}")
        check_backend(self.backend)
        if self.protocol == "off_on" and self.variant is None:
            raise ValueError("protocol off_on needs a variant (plasticity starts at the switch)")
        if self.variant is not None and not isinstance(self.variant, str):
            raise ValueError(f"a sweep's variant is a name, got {self.variant!r}")
        for step in self.switch_steps:
            resolve_variant(self.task, self.variant, step)  # unknown variant / bad step
        for name, values in self.params:
            if not values:
                raise ValueError(f"grid.params.{name} must list at least one value")
            if len(set(values)) != len(values):
                raise ValueError(f"grid.params.{name} repeats a value: {list(values)}")
        self.points().rule_values(self.rule)  # a foreign or non-finite parameter: now

    def points(self) -> Points:
        return Points.grid(self.etas, self.decays, self.protocol, dict(self.params) or None)

    @property
    def param_names(self) -> list[str]:
        return [name for name, _ in self.params]

    def n_points(self) -> int:
        n = len(self.etas) * len(self.decays)
        for _, values in self.params:
            n *= len(values)
        return n

    def settings(self) -> dict[str, Any]:
        """The manifest's settings (no ``params`` key for a published-rule-only grid, no
        ``weight_changes`` key when they are computed and no ``backend`` key for the exact
        one, so the fingerprints of existing sweeps do not change; the fast one's with its
        revision, ``evaluator.backend_identity``)."""
        out = asdict(self)
        if self.weight_changes:
            del out["weight_changes"]
        del out["backend"]
        out |= backend_identity(self.backend)
        if not self.params:
            del out["params"]
        else:
            out["params"] = {name: list(values) for name, values in self.params}
        return out

    def episodes(self, switch_step: int | None) -> Episodes:
        return Episodes(self.task, self.seeds, self.variant, switch_step, self.rule)


def network_rows(spec: SweepSpec, pool_rows: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """All rows of some pool networks (a worker's job)."""
    points = spec.points()
    # the frozen baseline first, then the grid (frozen grid points share its episodes); the
    # baseline takes the rule's defaults with no w_max clip
    base = {k: v[0] for k, v in points.rule_values(spec.rule).items()}
    base["w_max"] = np.inf
    params = {k: np.r_[base[k], v] for k, v in points.params.items()}
    with_base = Points(
        np.r_[0.0, points.eta], np.r_[0.0, points.decay], np.r_[0, points.protocol], params
    )
    # the switch step each requested step resolves to (the variant's default for None)
    steps = {
        switch: (
            resolve_variant(spec.task, spec.variant, switch)[1]
            if spec.variant is not None
            else None
        )
        for switch in spec.switch_steps
    }
    episodes = {switch: spec.episodes(switch) for switch in spec.switch_steps}  # built once
    rows = []
    for pool_row in pool_rows:
        net = network_of(pool_row, spec.task)
        for switch, step in steps.items():
            ev = evaluate(
                net, episodes[switch], with_base, spec.backend, weight_changes=spec.weight_changes
            )
            for i in range(1, len(with_base)):
                rows.append({
                    "network_id": int(pool_row["network_id"]),
                    "source": pool_row["source"],
                    "stratum": pool_row["stratum"],
                    "n_neurons": net.n_neurons,
                    "n_edges": net.n_edges,
                    "variant": spec.variant,
                    "switch_step": step,
                    "protocol": spec.protocol,
                    "eta": float(with_base.eta[i]),
                    "decay": float(with_base.decay[i]),
                    **{k: float(v[i]) for k, v in with_base.params.items()},
                    "rewards": ev.rewards[i].tolist(),
                    "phase1_rewards": ev.phase1_rewards[i].tolist(),
                    "phase2_rewards": ev.phase2_rewards[i].tolist(),
                    "lengths": ev.lengths[i].astype(np.int64).tolist(),
                    "mean_abs_dw": ev.mean_abs_dw[i].tolist(),
                    "phase1_mean_abs_dw": ev.phase1_mean_abs_dw[i].tolist(),
                    "phase2_mean_abs_dw": ev.phase2_mean_abs_dw[i].tolist(),
                    "baseline_rewards": ev.rewards[0].tolist(),
                    "baseline_phase1_rewards": ev.phase1_rewards[0].tolist(),
                    "baseline_lengths": ev.lengths[0].astype(np.int64).tolist(),
                })  # fmt: skip
    return rows


def select_networks(pool: pd.DataFrame, flt: dict[str, Any]) -> pd.DataFrame:
    """The filtered pool, in network-id order (deterministic: fixes the part layout)."""
    pool = pool.sort_values("network_id").reset_index(drop=True)
    strata = flt.get("strata")
    if strata:
        unknown = sorted(set(strata) - set(STRATA))
        if unknown:
            raise ValueError(f"unknown strata {unknown}; strata are {list(STRATA)}")
    rng = np.random.default_rng(int(flt.get("sample_seed") or 0))
    chosen = pool[pool.stratum.isin(strata)] if strata else pool
    weak_sample = flt.get("weak_sample")
    if weak_sample:
        weak = pool[pool.stratum == "weak"]
        take = rng.choice(len(weak), size=min(int(weak_sample), len(weak)), replace=False)
        chosen = pd.concat([chosen, weak.iloc[np.sort(take)]])
    per_stratum = flt.get("per_stratum")
    if per_stratum:
        groups = [
            g.iloc[np.sort(rng.choice(len(g), size=min(int(per_stratum), len(g)), replace=False))]
            for _, g in chosen.groupby("stratum", sort=True)
        ]
        chosen = pd.concat(groups) if groups else chosen.iloc[:0]
    chosen = chosen.drop_duplicates("network_id").sort_values("network_id")
    if flt.get("limit"):
        chosen = chosen.iloc[: int(flt["limit"])]
    return chosen.reset_index(drop=True)


def sweep_spec(cfg: DictConfig) -> SweepSpec:
    switch = cfg.switch_steps if cfg.switch_steps is not None else [None]
    variant = None if cfg.variant in (None, "none") else cfg.variant
    return SweepSpec(
        cfg.task,
        tuple(float(v) for v in cfg.grid.eta),
        tuple(float(v) for v in cfg.grid.decay),
        tuple(int(s) for s in cfg.seeds),
        variant,
        tuple(None if s is None else int(s) for s in switch),
        cfg.protocol,
        cfg.rule,
        grid_params(cfg),
        cfg.get("weight_changes", True),
        cfg.get("backend", "compiled"),
    )


def grid_params(cfg: DictConfig) -> tuple[tuple[str, tuple[float, ...]], ...]:
    """``grid.params.NAME: [...]`` of a study (null entries: not an axis)."""
    raw = cfg.grid.get("params") if "params" in cfg.grid else None
    if not raw:
        return ()
    raw = OmegaConf.to_container(raw) if OmegaConf.is_config(raw) else raw
    out = []
    for name, values in raw.items():
        if values is None:
            continue
        values = values if isinstance(values, list | tuple) else [values]
        if not all(isinstance(v, int | float) for v in values):
            raise ValueError(f"grid.params.{name} must be numbers, got {values}")
        out.append((str(name), tuple(float(v) for v in values)))
    return tuple(out)


def import_command(cfg: DictConfig) -> int:
    """``morphoplast sweep import=FILE``: a published sweep file as a sweep dataset."""
    from .analysis.importing import import_sweep

    source = Path(str(cfg["import"]))
    name = str(cfg.get("import_name") or source.name.split(".")[0])
    # the study's default paths (outputs/.../<study name>) follow the imported name
    out = Path(cfg.out)
    if str(cfg.out) == f"outputs/sweeps/{cfg.name}":
        out = Path("outputs") / "sweeps" / name
    analysis_out = Path(cfg.analysis_out)
    if str(cfg.analysis_out) == f"outputs/analysis/{cfg.name}":
        analysis_out = Path("outputs") / "analysis" / name
    variant = None if cfg.variant in (None, "none") else str(cfg.variant)
    try:
        settings = import_sweep(
            source,
            out,
            name,
            task=cfg.task,
            seeds=[int(s) for s in cfg.seeds],
            variant=variant,
            protocol=str(cfg.protocol) if cfg.protocol else None,
        )
    except (ValueError, FileNotFoundError, KeyError) as exc:
        raise UsageError(str(exc)) from None
    manifest = read_manifest(out)
    print(
        f"sweep {name}: imported {manifest.get('rows', 0):,} rows of "
        f"{manifest.get('networks', 0):,} networks from {source} "
        f"({settings['imported']['format']}, per-row means) into {out}"
    )
    if cfg.analyze:
        from .analyze import analyze_sweeps

        analyze_sweeps(
            {name: out}, analysis_out, cfg.tracking_uri, cfg.mlflow_experiment, task=cfg.task
        )
    return 0


def sweep_command(cfg: DictConfig) -> int:
    if cfg.get("import"):
        return import_command(cfg)
    try:
        spec = sweep_spec(cfg)
        pool_dir = Path(cfg.pool)
        pool_manifest = read_manifest(pool_dir)
        pool_task = pool_manifest["settings"]["task"]
        if pool_task != spec.task:
            raise ValueError(
                f"pool {pool_dir} is a {pool_task} pool, the sweep's task is {spec.task}"
            )
        flt = OmegaConf.to_container(cfg.filter)
        networks = select_networks(read_parts(pool_dir), flt)
        if networks.empty:
            raise ValueError(f"the filter {flt} leaves no networks of {pool_dir}")
        settings = {
            "kind": "sweep",
            "name": cfg.name,
            **spec.settings(),
            "filter": flt,
            "pool": str(pool_dir.resolve()),
            "pool_fingerprint": pool_manifest["fingerprint"],
            "chunk": int(cfg.chunk),
        }
        writer = PartWriter(Path(cfg.out), sweep_schema(spec.param_names), settings).open()
        executor = make_executor(cfg.executor.kind, cfg.executor.workers, cfg.executor.address)
    except (ValueError, FileNotFoundError, TypeError) as exc:
        raise UsageError(str(exc)) from None
    records = networks.to_dict("records")
    chunk = int(cfg.chunk)
    jobs = [(network_rows, (spec, records[i : i + chunk])) for i in range(0, len(records), chunk)]
    t0 = time.perf_counter()
    try:
        ran = _run_chunks(writer, jobs, executor, f"sweep {cfg.name}")
    finally:
        executor.close()
    seconds = time.perf_counter() - t0
    n_rows = len(records) * len(spec.switch_steps) * spec.n_points()
    writer.finish(networks=len(records), rows=n_rows, seeds=list(spec.seeds))
    print(
        f"sweep {cfg.name}: {len(records)} networks, {n_rows} rows in {cfg.out} "
        f"({ran} of {len(jobs)} parts computed now, {seconds:.1f} s)"
    )
    if cfg.analyze:  # a grid over named parameters gets the per-parameter analysis
        from .analyze import analyze_sweeps

        analyze_sweeps(
            {cfg.name: Path(cfg.out)},
            Path(cfg.analysis_out),
            cfg.tracking_uri,
            cfg.mlflow_experiment,
            task=spec.task,
        )
    return 0
