"""Live progress for long commands: what is done, what runs now, how fast, ETA.

On a terminal: live bars (rich for campaigns, tqdm for pools and sweeps). Off a terminal
(nohup, a cluster job's log, a pipe) a bar would print nothing for minutes, so a plain
progress line goes to stderr every ``MORPHOPLAST_PROGRESS_INTERVAL`` seconds (default 30)
instead.
"""

from __future__ import annotations

import os
import sys
import threading
import time
from collections.abc import Callable

INTERVAL_ENV = "MORPHOPLAST_PROGRESS_INTERVAL"
DEFAULT_INTERVAL = 30.0


def progress_interval() -> float:
    """Seconds between progress lines off a terminal (``MORPHOPLAST_PROGRESS_INTERVAL``)."""
    text = os.environ.get(INTERVAL_ENV, "").strip()
    if not text:
        return DEFAULT_INTERVAL
    try:
        value = float(text)
    except ValueError:
        value = float("nan")
    if not value > 0:  # also NaN
        from .errors import UsageError

        raise UsageError(f"{INTERVAL_ENV} must be a positive number of seconds, got {text!r}")
    return value


def duration(seconds: float) -> str:
    seconds = int(round(seconds))
    h, rest = divmod(seconds, 3600)
    m, s = divmod(rest, 60)
    return f"{h}h{m:02d}m{s:02d}s" if h else f"{m}m{s:02d}s" if m else f"{s}s"


class Heartbeat:
    """A background thread printing ``describe()`` on ``stream`` every ``interval`` s."""

    def __init__(self, describe: Callable[[], str], interval: float, stream=None):
        self.describe = describe
        self.interval = interval
        self.stream = stream
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name="progress", daemon=True)

    def start(self) -> Heartbeat:
        self._thread.start()
        return self

    def _run(self) -> None:
        while not self._stop.wait(self.interval):
            self.say(self.describe())

    def say(self, text: str) -> None:
        print(text, file=self.stream or sys.stderr, flush=True)

    def stop(self) -> None:
        self._stop.set()
        if self._thread.is_alive():
            self._thread.join()


class ChunkProgress:
    """Progress of a pool or sweep: parts (or networks) done of a total."""

    def __init__(self, desc: str, total: int, initial: int = 0, unit: str = "part"):
        from tqdm import tqdm

        self.desc, self.total, self.unit = desc, total, unit
        self.done = self._initial = initial
        self._t0 = time.perf_counter()
        self.live = sys.stderr.isatty()
        self._bar = (
            tqdm(total=total, initial=initial, desc=desc, unit=unit, file=sys.stderr)
            if self.live
            else None
        )
        self._beat = None if self.live else Heartbeat(self.line, progress_interval()).start()

    def line(self) -> str:
        elapsed = time.perf_counter() - self._t0
        text = f"{self.desc}: {self.done}/{self.total} {self.unit}s"
        if self.total:
            text += f" ({100 * self.done / self.total:.0f}%)"
        text += f", {duration(elapsed)} elapsed"
        rate = (self.done - self._initial) / elapsed if elapsed > 0 else 0.0
        if rate > 0 and self.done < self.total:
            text += f", about {duration((self.total - self.done) / rate)} left"
        return text

    def update(self, n: int = 1) -> None:
        self.done += n
        if self._bar is not None:
            self._bar.update(n)

    def close(self) -> None:
        if self._bar is not None:
            self._bar.close()
        if self._beat is not None:
            self._beat.stop()
            self._beat.say(self.line() + (" - done" if self.done >= self.total else ""))
            self._beat = None

    def __enter__(self) -> ChunkProgress:
        return self

    def __exit__(self, *exc) -> None:
        self.close()


class CampaignProgress:
    """Two bars: runs of the campaign, generations of the current run; plus the current
    best fitness and evaluations per second. Off a terminal it prints one line per run and
    a progress line every :func:`progress_interval` seconds."""

    def __init__(self, n_runs: int, population: int, enabled: bool = True):
        # imported here: every command imports this module, only campaigns draw with rich
        from rich.console import Console
        from rich.progress import (
            BarColumn,
            MofNCompleteColumn,
            Progress,
            TextColumn,
            TimeElapsedColumn,
            TimeRemainingColumn,
        )

        self.console = Console(stderr=True)
        self.live = enabled and self.console.is_terminal
        self.enabled = enabled
        self.population = population
        self.n_runs = n_runs
        self._runs_done = 0
        self._name = None
        self._generation = None  # (generation, of, best fitness) of the current run
        interval = progress_interval() if enabled and not self.live else None
        self._progress = Progress(
            TextColumn("{task.description}"), BarColumn(), MofNCompleteColumn(),
            TextColumn("{task.fields[info]}"), TimeElapsedColumn(), TimeRemainingColumn(),
            console=self.console, disable=not self.live,
        )  # fmt: skip
        self._runs = self._progress.add_task("runs", total=n_runs, info="")
        self._gens = None
        self._evals = 0
        self._t0 = time.perf_counter()
        self._beat = None if interval is None else Heartbeat(self.line, interval)

    def __enter__(self) -> CampaignProgress:
        self._progress.__enter__()
        if self._beat is not None:
            self._beat.start()
        return self

    def __exit__(self, *exc) -> None:
        if self._beat is not None:
            self._beat.stop()
        self._progress.__exit__(*exc)

    def line(self) -> str:
        """The progress line printed off a terminal."""
        elapsed = time.perf_counter() - self._t0
        text = f"campaign: {self._runs_done}/{self.n_runs} runs done"
        if self._name is not None and self._generation is not None:
            generation, of, best = self._generation
            text += f"; run {self._name}: generation {generation}/{of}, best {best:.4f}"
        elif self._name is not None:
            text += f"; run {self._name} starting"
        rate = self._evals / elapsed if elapsed > 0 else 0.0
        return text + f"; {rate:.1f} eval/s, {duration(elapsed)} elapsed"

    def _say(self, text: str) -> None:
        if self.enabled and not self.live:
            print(text, file=sys.stderr, flush=True)

    def skip(self, name: str) -> None:
        self._progress.advance(self._runs)
        self._runs_done += 1
        self._say(f"run {name}: already finished")

    def start_run(self, name: str, generations: int) -> None:
        if self._gens is not None:
            self._progress.remove_task(self._gens)
        self._gens = self._progress.add_task(f"run {name}", total=generations + 1, info="")
        self._name = name
        self._generation = None
        self._of = generations

    def generation(self, stats: dict) -> None:
        self._evals += stats["evaluations"]
        rate = self._evals / max(time.perf_counter() - self._t0, 1e-9)
        info = f"best {stats['best_fitness']:.4f}  {rate:.1f} eval/s"
        self._progress.update(self._gens, completed=stats["generation"] + 1, info=info)
        self._generation = (stats["generation"], self._of, stats["best_fitness"])

    def end_run(self, stats: dict) -> None:
        self._progress.advance(self._runs)
        self._runs_done += 1
        self._say(
            f"run {self._name}: generation {stats['generation']}, "
            f"best fitness {stats['best_fitness']:.4f}"
        )
