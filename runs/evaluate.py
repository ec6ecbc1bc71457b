"""``morphoplast evaluate``: genomes x a plasticity grid x seeds -> JSONL rows.

Each input line is developed for the task, then evaluated on every (eta, decay) pair of
the command's grid and its seeds, or on the line's own ``eta`` / ``decay`` / ``seeds``
(``pool_eval_seeds``) / ``switch`` when it carries them, as GA individuals and pool
records do; so a whole GA population file is evaluated in one call.
"""

from __future__ import annotations

import sys
from typing import Any

import numpy as np
from omegaconf import DictConfig, OmegaConf
from tqdm import tqdm

from ..development import GenomeError
from ..envs.tasks import task_spec
from ..evaluation.evaluator import (
    Episodes,
    Points,
    check_backend,
    check_network_fits,
    evaluate,
)
from ..fileio import atomic_write
from .develop import grow, limits_of
from .errors import UsageError
from .records import (
    InputError,
    error_record,
    genome_of,
    read_records,
    write_jsonl_line,
)


def _as_list(value: Any) -> list:
    if OmegaConf.is_config(value):
        value = OmegaConf.to_container(value)
    return list(value) if isinstance(value, list | tuple) else [value]


def checked_decays(values: list, where: str = "decay") -> list:
    """Lambda values of the rule's domain, [0, 1] (the decay pulls the plastic part back
    towards zero; below 0 it pushes it away, above 1 it flips its sign)."""
    bad = [v for v in values if not (isinstance(v, int | float) and 0.0 <= v <= 1.0)]
    if bad:
        raise ValueError(
            f"{where} (lambda) values must lie in [0, 1], the rule's domain; got {bad}"
        )
    return values


def checked_flag(cfg: DictConfig, name: str) -> bool:
    """A true/false setting of the command (anything else is a UsageError)."""
    value = cfg.get(name, True)
    if not isinstance(value, bool):
        raise UsageError(f"{name} must be true or false, got {value!r}")
    return value


def rule_params(cfg: DictConfig) -> dict[str, list]:
    """``params.NAME=[...]`` of the command (null entries: the rule's default)."""
    raw = cfg.get("params") or {}
    if OmegaConf.is_config(raw):
        raw = OmegaConf.to_container(raw)
    return {str(k): _as_list(v) for k, v in raw.items() if v is not None}


def command_settings(cfg: DictConfig) -> tuple[Episodes, Points]:
    """The command's default episodes and grid; every problem is a UsageError."""
    try:
        task_spec(cfg.task)
        variant = None if cfg.variant in (None, "none") else cfg.variant
        episodes = Episodes(
            cfg.task, tuple(_as_list(cfg.seeds)), variant, cfg.switch_step, cfg.rule
        )
        points = Points.grid(
            _as_list(cfg.eta), checked_decays(_as_list(cfg.decay)), cfg.protocol, rule_params(cfg)
        )
        points.rule_values(episodes.rule)  # unknown or non-finite parameters: before work
    except (ValueError, TypeError) as exc:
        raise UsageError(str(exc)) from None
    return episodes, points


def line_settings(
    record: dict, episodes: Episodes, points: Points, protocol: str
) -> tuple[Episodes, Points]:
    """Settings a record carries replace the command's: its eta/decay grid, its seeds, its
    physics switch."""
    seeds = record.get("seeds", record.get("pool_eval_seeds"))
    switch = record.get("switch")
    if seeds is not None or switch is not None:
        variant, step = episodes.variant, episodes.switch_step
        if isinstance(switch, dict):
            variant, step = switch.get("variant"), switch.get("switch_step")
        episodes = Episodes(
            episodes.task, tuple(seeds or episodes.seeds), variant, step, episodes.rule
        )
    if "eta" in record or "decay" in record:
        etas = _as_list(record.get("eta", 0.0))
        decays = checked_decays(_as_list(record.get("decay", 0.0)), "the line's decay")
        params = {k: np.unique(v).tolist() for k, v in points.params.items()}
        params.update({k: _as_list(v) for k, v in (record.get("params") or {}).items()})
        points = Points.grid(etas, decays, protocol, params)
    elif record.get("params"):
        params = {k: _as_list(v) for k, v in record["params"].items()}
        points = Points.grid(np.unique(points.eta), np.unique(points.decay), protocol, params)
    return episodes, points


def result_rows(index: int, line: int, points: Points, ev, task: str) -> list[dict]:
    fitness = ev.fitness(task)
    rows = []
    for i in range(len(points)):
        rows.append({
            "input": index,
            "line": line,
            "eta": float(points.eta[i]),
            "decay": float(points.decay[i]),
            **{k: float(v[i]) for k, v in points.params.items()},
            "evaluated": ev.evaluated,
            "fitness": float(fitness[i]),
            "rewards": _floats(ev.rewards[i]),
            "phase1_rewards": _floats(ev.phase1_rewards[i]),
            "phase2_rewards": _floats(ev.phase2_rewards[i]),
            "lengths": _floats(ev.lengths[i]),
            "mean_abs_dw": _floats(ev.mean_abs_dw[i]),
            "phase1_mean_abs_dw": _floats(ev.phase1_mean_abs_dw[i]),
            "phase2_mean_abs_dw": _floats(ev.phase2_mean_abs_dw[i]),
        })  # fmt: skip
    return rows


def _floats(a: np.ndarray) -> list:
    return [None if np.isnan(v) else float(v) for v in a]


def evaluate_command(cfg: DictConfig) -> int:
    episodes, points = command_settings(cfg)
    spec = task_spec(cfg.task)
    limits = limits_of(cfg)
    weight_changes = checked_flag(cfg, "weight_changes")
    try:
        backend = check_backend(cfg.get("backend", "compiled"))
    except ValueError as exc:
        raise UsageError(str(exc)) from None
    try:
        records = read_records(cfg.input)
    except InputError as exc:
        raise UsageError(str(exc)) from None
    failures = 0
    with atomic_write(cfg.out) as out:
        progress = tqdm(records, desc="evaluate", unit="genome", disable=None, file=sys.stderr)
        for index, (line, record) in enumerate(progress):
            try:
                genome = genome_of(record)
                net = grow(genome, spec, limits)
                check_network_fits(net, spec)  # too few outputs for the action space
                line_episodes, line_points = line_settings(record, episodes, points, cfg.protocol)
                ev = evaluate(net, line_episodes, line_points, backend, weight_changes)
            except (GenomeError, ValueError, TypeError) as exc:
                failures += 1
                write_jsonl_line(out, error_record(line, exc))
                continue
            for row in result_rows(index, line, line_points, ev, cfg.task):
                write_jsonl_line(out, row)
    if failures:
        print(
            f"evaluate: {failures} of {len(records)} input line(s) failed; "
            f"see their error lines in {cfg.out}",
            file=sys.stderr,
        )
        return 1
    return 0
