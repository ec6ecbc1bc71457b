"""``morphoplast develop`` and ``morphoplast show``."""

from __future__ import annotations

import sys

from omegaconf import DictConfig
from tqdm import tqdm

from ..development import Genome, GenomeError, Network
from ..development.dominant import develop_with_dominant
from ..development.grow import DevelopmentLimits
from ..envs.tasks import TaskSpec, task_spec
from ..fileio import atomic_write
from .errors import UsageError
from .records import (
    InputError,
    error_record,
    genome_of,
    read_records,
    write_jsonl_line,
)


def _task(cfg: DictConfig):
    try:
        return task_spec(cfg.task)
    except ValueError as exc:
        raise UsageError(str(exc)) from None


def _records(path: str):
    try:
        return read_records(path)
    except InputError as exc:
        raise UsageError(str(exc)) from None


def limits_of(cfg: DictConfig) -> DevelopmentLimits:
    """The command's ``limits`` (grid cells, growth steps) on one genome's development."""
    try:
        return DevelopmentLimits(int(cfg.limits.max_cells), int(cfg.limits.max_growth_steps))
    except (ValueError, TypeError) as exc:
        raise UsageError(str(exc)) from None


def grow(genome: Genome, spec: TaskSpec, limits: DevelopmentLimits) -> Network:
    """``genome``'s controller for the task, with each neuron's dominant morphogen. Over
    ``limits``, or needing more memory than there is, it raises a GenomeError (an error
    line) instead of stopping the command."""
    try:
        return develop_with_dominant(genome, spec.obs_dim, spec.n_actions, limits)
    except MemoryError:
        raise GenomeError(
            f"out of memory developing this genome (a {genome.size_x} x {genome.size_y} grid, "
            f"max_axon_length {genome.max_axon_length}); lower limits.max_cells to refuse "
            "such genomes before they are developed"
        ) from None


def develop_command(cfg: DictConfig) -> int:
    """One JSONL line per input record, in input order; bad records become error lines."""
    spec = _task(cfg)
    limits = limits_of(cfg)
    records = _records(cfg.input)
    failures = 0
    with atomic_write(cfg.out) as out:
        for line, record in tqdm(
            records, desc="develop", unit="genome", disable=None, file=sys.stderr
        ):
            try:
                net = grow(genome_of(record), spec, limits)
                out.write(net.to_json() + "\n")  # write_jsonl_line's text, faster
            except GenomeError as exc:
                failures += 1
                write_jsonl_line(out, error_record(line, exc))
    if failures:
        print(
            f"develop: {failures} of {len(records)} input line(s) failed; "
            f"see their error lines in {cfg.out}",
            file=sys.stderr,
        )
        return 1
    return 0


def show_command(cfg: DictConfig) -> int:
    """PNG of one genome's development (the first record of the input, or ``line=K``)."""
    from ..development.show import development_figure

    spec = _task(cfg)
    records = _records(cfg.input)
    chosen = [r for r in records if r[0] == cfg.line] if cfg.line else records[:1]
    if not chosen:
        raise UsageError(f"input has no line {cfg.line}")
    line, record = chosen[0]
    try:
        genome = genome_of(record)
    except GenomeError as exc:
        raise UsageError(f"line {line}: {exc}") from None
    try:
        conn = development_figure(
            genome, spec.obs_dim, spec.n_actions, cfg.out, steps=tuple(cfg.steps)
        )
    except GenomeError as exc:  # over the (default) development limits
        raise UsageError(f"line {line}: {exc}") from None
    print(f"wrote {cfg.out}: {conn.n_neurons} neurons, {conn.n_edges} connections")
    return 0
