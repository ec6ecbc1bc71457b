"""Where a batch of evaluations runs: in this process, in local worker processes, or on a
Dask distributed cluster. Every executor returns results in input order, and evaluation is
a pure function of its job, so results do not depend on the executor or worker count.
"""

from __future__ import annotations

import multiprocessing
import os
from collections.abc import Callable, Sequence
from concurrent.futures import ProcessPoolExecutor
from functools import partial
from typing import Any

EXECUTORS = ("serial", "processes", "dask")


def _chunks(items: Sequence, n_chunks: int) -> list[list]:
    n_chunks = max(1, min(n_chunks, len(items)))
    size, extra = divmod(len(items), n_chunks)
    out, start = [], 0
    for k in range(n_chunks):
        stop = start + size + (1 if k < extra else 0)
        out.append(list(items[start:stop]))
        start = stop
    return out


def _run_chunk(fn: Callable, chunk: list) -> list:
    return [fn(item) for item in chunk]


def _worker_init() -> None:
    # One compute thread per worker process: parallelism comes from the processes.
    os.environ.setdefault("OMP_NUM_THREADS", "1")
    os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")


class SerialExecutor:
    name = "serial"

    def map(self, fn: Callable, items: Sequence) -> list:
        return [fn(item) for item in items]

    def close(self) -> None:
        pass


class ProcessExecutor:
    """A pool of local worker processes (spawned, so each starts clean)."""

    name = "processes"

    def __init__(self, workers: int | None = None):
        self.workers = workers or os.cpu_count() or 1
        self._pool = ProcessPoolExecutor(
            max_workers=self.workers,
            mp_context=multiprocessing.get_context("spawn"),
            initializer=_worker_init,
        )

    def map(self, fn: Callable, items: Sequence) -> list:
        if not items:
            return []
        chunks = _chunks(items, 4 * self.workers)  # a few chunks each: balance + low overhead
        results: list = []
        for part in self._pool.map(partial(_run_chunk, fn), chunks):
            results.extend(part)
        return results

    def close(self) -> None:
        self._pool.shutdown(wait=True, cancel_futures=True)


class DaskExecutor:
    """A Dask distributed cluster: ``address`` of a running scheduler, or a LocalCluster
    of ``workers`` processes started here."""

    name = "dask"

    def __init__(self, address: str | None = None, workers: int | None = None):
        from dask.distributed import Client, LocalCluster

        self._cluster = None
        if address:
            self._client = Client(address)
        else:
            self._cluster = LocalCluster(
                n_workers=workers or os.cpu_count() or 1,
                threads_per_worker=1,
                processes=True,
                dashboard_address=None,
            )
            self._client = Client(self._cluster)
        self.workers = len(self._client.scheduler_info()["workers"]) or 1

    def map(self, fn: Callable, items: Sequence) -> list:
        if not items:
            return []
        chunks = _chunks(items, 4 * self.workers)
        futures = self._client.map(partial(_run_chunk, fn), chunks, pure=False)
        results: list = []
        for part in self._client.gather(futures):
            results.extend(part)
        return results

    def close(self) -> None:
        self._client.close()
        if self._cluster is not None:
            self._cluster.close()


def make_executor(
    kind: str = "serial", workers: int | None = None, address: str | None = None
) -> Any:
    if kind == "serial":
        return SerialExecutor()
    if kind == "processes":
        return ProcessExecutor(workers)
    if kind == "dask":
        return DaskExecutor(address, workers)
    raise ValueError(f"unknown executor {kind!r}; executors are {', '.join(EXECUTORS)}")
