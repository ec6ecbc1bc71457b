"""Live progress for long commands (rich): what is done, what runs now, how fast, ETA."""

from __future__ import annotations

import sys
import time

from rich.console import Console
from rich.progress import (
    BarColumn,
    MofNCompleteColumn,
    Progress,
    TextColumn,
    TimeElapsedColumn,
    TimeRemainingColumn,
)


class CampaignProgress:
    """Two bars: runs of the campaign, generations of the current run; plus the current
    best fitness and evaluations per second. Off a terminal it prints one line per run."""

    def __init__(self, n_runs: int, population: int, enabled: bool = True):
        self.console = Console(stderr=True)
        self.live = enabled and self.console.is_terminal
        self.enabled = enabled
        self.population = population
        self._progress = Progress(
            TextColumn("{task.description}"), BarColumn(), MofNCompleteColumn(),
            TextColumn("{task.fields[info]}"), TimeElapsedColumn(), TimeRemainingColumn(),
            console=self.console, disable=not self.live,
        )  # fmt: skip
        self._runs = self._progress.add_task("runs", total=n_runs, info="")
        self._gens = None
        self._evals = 0
        self._t0 = time.perf_counter()

    def __enter__(self) -> CampaignProgress:
        self._progress.__enter__()
        return self

    def __exit__(self, *exc) -> None:
        self._progress.__exit__(*exc)

    def _say(self, text: str) -> None:
        if self.enabled and not self.live:
            print(text, file=sys.stderr, flush=True)

    def skip(self, name: str) -> None:
        self._progress.advance(self._runs)
        self._say(f"run {name}: already finished")

    def start_run(self, name: str, generations: int) -> None:
        if self._gens is not None:
            self._progress.remove_task(self._gens)
        self._gens = self._progress.add_task(f"run {name}", total=generations + 1, info="")
        self._name = name

    def generation(self, stats: dict) -> None:
        self._evals += stats["evaluations"]
        rate = self._evals / max(time.perf_counter() - self._t0, 1e-9)
        info = f"best {stats['best_fitness']:.4f}  {rate:.1f} eval/s"
        self._progress.update(self._gens, completed=stats["generation"] + 1, info=info)

    def end_run(self, stats: dict) -> None:
        self._progress.advance(self._runs)
        self._say(
            f"run {self._name}: generation {stats['generation']}, "
            f"best fitness {stats['best_fitness']:.4f}"
        )
