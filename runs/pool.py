"""``morphoplast pool``: random genomes from consecutive seeds -> valid networks with their
baseline and stratum (spec sections 5-6), as a resumable Parquet dataset.

Network ``i`` is the genome sampled with seed ``start_seed + i``; it is kept if it develops
into >= ``min_neurons`` neurons and >= ``min_edges`` edges, and its baseline is the frozen
network on reset seeds ``seed .. seed + episodes - 1``. With the published start seeds
(CartPole 3,000,000 on 10x10; Acrobot 5,000,000 on 20x20) this regenerates the published
pools. ``n_valid=K`` instead of ``n_seeds=N`` samples seeds in order until K networks are
valid (the published CartPole pool: its 50,000 networks come from 194,821 seeds). The
result is the first K valid networks of a larger ``n_seeds`` pool, and resumes like one.
``control=true`` instead builds the random-RNN control pool from a pool's competent
networks.
"""

from __future__ import annotations

import json
import sys
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import numpy as np
from omegaconf import DictConfig

from ..development import Genome, Network, controller_network, random_genome
from ..development.grow import DEFAULT_LIMITS, DevelopmentLimits, develop
from ..development.random_graph import random_connections
from ..envs.tasks import task_spec
from ..evaluation.evaluator import Episodes, Points, evaluate
from ..evo.executors import make_executor
from .develop import limits_of
from .errors import UsageError
from .parts import PartWriter, read_manifest, read_parts
from .progress import ChunkProgress
from .schema import POOL_SCHEMA

# The published pools: network i is the genome of seed start + i on this grid.
PUBLISHED = {  # spec section 6: both published pools keep networks of >= 6 neurons
    "cartpole": {"start_seed": 3_000_000, "size": 10, "min_neurons": 6},
    "acrobot": {"start_seed": 5_000_000, "size": 20, "min_neurons": 6},
}
DEFAULT_SEEDS = 1000  # n_seeds when neither n_seeds nor n_valid is given


@dataclass(frozen=True)
class PoolSpec:
    task: str
    start_seed: int
    n_seeds: int | None  # sample these many seeds, or (None) ...
    size_x: int
    size_y: int
    growth_steps: int = 200
    morphogens: int = 3
    min_neurons: int = 6
    min_edges: int = 5
    episodes: int = 20
    chunk: int = 500  # seeds per Parquet part
    n_valid: int | None = None  # ... until these many networks are valid

    def __post_init__(self) -> None:
        task_spec(self.task)
        if (self.n_seeds is None) == (self.n_valid is None):
            raise ValueError("give n_seeds= (seeds to sample) or n_valid= (valid networks to "
                             "keep), not both")  # fmt: skip
        counts = ("n_seeds",) if self.n_valid is None else ("n_valid",)
        for name in (*counts, "size_x", "size_y", "growth_steps", "episodes", "chunk"):
            if getattr(self, name) < 1:
                raise ValueError(f"pool.{name} must be >= 1, got {getattr(self, name)}")
        if self.start_seed < 0:
            raise ValueError(f"pool.start_seed must be >= 0, got {self.start_seed}")

    def settings(self) -> dict[str, Any]:
        """The manifest's settings (an ``n_seeds`` pool's are what they always were)."""
        settings = asdict(self)
        del settings["n_valid" if self.n_valid is None else "n_seeds"]
        return {"kind": "pool", **settings}


def baseline(net: Network, task: str, seeds: list[int]) -> np.ndarray:
    return evaluate(net, Episodes(task, tuple(seeds)), Points.one()).rewards[0]


def pool_row(
    network_id: int,
    seed: int,
    net: Network,
    task: str,
    seeds: list[int],
    *,
    genome: str | None = None,
    edges: str | None = None,
    source: str = "morphonas",
    source_network: int | None = None,
) -> dict[str, Any]:
    rewards = baseline(net, task, seeds)
    mean = float(rewards.mean())
    return {
        "network_id": network_id, "seed": seed, "source": source,
        "source_network": network_id if source_network is None else source_network,
        "genome": genome, "edges": edges,
        "n_neurons": net.n_neurons, "n_edges": net.n_edges,
        "baseline_seeds": list(seeds), "baseline_rewards": rewards.tolist(),
        "baseline_mean": mean, "stratum": task_spec(task).stratum(mean),
    }  # fmt: skip


def _grow(genome: Genome, task: str, limits: DevelopmentLimits | None) -> Network:
    spec = task_spec(task)
    return controller_network(develop(genome, limits), spec.obs_dim, spec.n_actions)


def genome_chunk(
    spec: PoolSpec, first: int, stop: int, limits: DevelopmentLimits = DEFAULT_LIMITS
) -> list[dict[str, Any]]:
    """The valid networks among network ids [first, stop) (a worker's job)."""
    rows = []
    for network_id in range(first, stop):
        seed = spec.start_seed + network_id
        genome = random_genome(seed, spec.size_x, spec.size_y, spec.growth_steps, spec.morphogens)
        net = _grow(genome, spec.task, limits)
        if net.n_neurons < spec.min_neurons or net.n_edges < spec.min_edges:
            continue
        rows.append(
            pool_row(
                network_id,
                seed,
                net,
                spec.task,
                list(range(seed, seed + spec.episodes)),
                genome=genome.to_json(),
            )
        )
    return rows


def control_chunk(
    task: str, per_network: int, control_seed: int, sources: list[dict[str, Any]]
) -> list[dict[str, Any]]:
    """``per_network`` random digraphs matched in N and E to each source network."""
    spec = task_spec(task)
    rows = []
    for src in sources:
        for k in range(per_network):
            index = int(src["network_id"]) * per_network + k
            seed = control_seed + index
            conn = random_connections(
                int(src["n_neurons"]), int(src["n_edges"]), np.random.default_rng(seed)
            )
            net = controller_network(conn, spec.obs_dim, spec.n_actions)
            edges = json.dumps(
                [
                    [int(s), int(t), float(w)]
                    for s, t, w in zip(conn.source, conn.target, conn.weight, strict=True)
                ]
            )
            rows.append(
                pool_row(
                    index,
                    seed,
                    net,
                    task,
                    list(src["baseline_seeds"]),
                    edges=edges,
                    source="random",
                    source_network=int(src["network_id"]),
                )
            )
    return rows


def matched_chunk(
    task: str,
    per_network: int,
    control_seed: int,
    grid: tuple[int, int],
    distribution: dict[str, Any],
    sources: list[dict[str, Any]],
) -> list[dict[str, Any]]:
    """``per_network`` matched random RNNs (EXTENSIONS.md E4) per source network."""
    from ..evo.encodings.matched_control import LengthDistribution, matched_connections

    spec = task_spec(task)
    dist = LengthDistribution.from_dict(distribution)
    rows = []
    for src in sources:
        for k in range(per_network):
            index = int(src["network_id"]) * per_network + k
            seed = control_seed + index
            conn = matched_connections(
                int(src["n_neurons"]), int(src["n_edges"]), *grid, dist,
                np.random.default_rng(seed),
            )  # fmt: skip
            net = controller_network(conn, spec.obs_dim, spec.n_actions)
            edges = json.dumps(
                [
                    [int(s), int(t), float(w)]
                    for s, t, w in zip(conn.source, conn.target, conn.weight, strict=True)
                ]
            )
            rows.append(
                pool_row(
                    index, seed, net, task, list(src["baseline_seeds"]), edges=edges,
                    source="matched", source_network=int(src["network_id"]),
                )
            )  # fmt: skip
    return rows


def import_chunk(
    task: str, records: list[dict[str, Any]], limits: DevelopmentLimits = DEFAULT_LIMITS
) -> list[dict[str, Any]]:
    """Pool rows for given genomes (e.g. the published pool files): each record's
    ``network_id`` (or its line index), ``seed`` and baseline seeds (``pool_eval_seeds``,
    ``seeds``, else seed .. seed + 19, else 42..61)."""
    rows = []
    for index, record in records:
        genome = Genome.from_dict(record)
        net = _grow(genome, task, limits)
        seed = int(record.get("seed", -1))
        seeds = (
            record.get("pool_eval_seeds")
            or record.get("seeds")
            or (list(range(seed, seed + 20)) if seed >= 0 else list(range(42, 62)))
        )
        rows.append(
            pool_row(
                int(record.get("network_id", index)),
                seed,
                net,
                task,
                [int(s) for s in seeds],
                genome=genome.to_json(),
            )
        )
    return rows


def network_of(row: dict[str, Any], task: str) -> Network:
    """Rebuild a pool row's controller: develop its genome, or read its control edges.

    No development limits here: the pool developed this genome under its own."""
    spec = task_spec(task)
    if isinstance(row.get("genome"), str) and row["genome"]:  # pandas 3 reads a null as NaN
        return _grow(Genome.from_dict(json.loads(row["genome"])), task, None)
    edges = json.loads(row["edges"])
    ids = list(range(1, int(row["n_neurons"]) + 1))
    return Network.from_record({"neuron_ids": ids, "edges": edges}, spec.obs_dim, spec.n_actions)


def _run_chunks(writer: PartWriter, jobs: list, executor, desc: str) -> int:
    """Run the jobs whose parts are missing, a window at a time, writing parts in order."""
    todo = [(i, job) for i, job in enumerate(jobs) if not writer.done(i)]
    window = max(2 * getattr(executor, "workers", 1), 2)
    with ChunkProgress(desc, len(jobs), len(jobs) - len(todo)) as progress:
        for start in range(0, len(todo), window):
            batch = todo[start : start + window]
            results = executor.map(_call, [job for _, job in batch])
            for (index, _), rows in zip(batch, results, strict=True):
                writer.write(index, rows)
                progress.update(1)
    return len(todo)


def _call(job):
    fn, args = job
    return fn(*args)


def _run_until_valid(
    writer: PartWriter, spec: PoolSpec, executor, limits: DevelopmentLimits
) -> int:
    """Chunks of ``spec.chunk`` seeds in order until ``spec.n_valid`` networks are valid;
    the last part is cut at the n_valid-th. Parts already written count (resume)."""
    import pyarrow.parquet as pq

    index = valid = 0
    while writer.done(index):
        valid += pq.ParquetFile(writer.path(index)).metadata.num_rows
        index += 1
    window = max(2 * getattr(executor, "workers", 1), 2)
    ran = 0
    with ChunkProgress("pool", spec.n_valid, min(valid, spec.n_valid), "valid network") as bar:
        while valid < spec.n_valid:
            firsts = [(index + j) * spec.chunk for j in range(window)]
            jobs = [(genome_chunk, (spec, first, first + spec.chunk, limits)) for first in firsts]
            for rows in executor.map(_call, jobs):
                rows = rows[: spec.n_valid - valid]
                writer.write(index, rows)
                index, valid, ran = index + 1, valid + len(rows), ran + 1
                bar.update(len(rows))
                if valid >= spec.n_valid:
                    break
    return ran


def pool_command(cfg: DictConfig) -> int:
    out = Path(cfg.out)
    executor = None
    limits = limits_of(cfg)
    try:
        if cfg.n_valid is not None and (cfg.control.enabled or cfg.input):
            raise ValueError("n_valid= applies to sampled pools, not to input= or control")
        if cfg.control.enabled:
            writer, jobs = _control_jobs(cfg, out)
        elif cfg.input:
            writer, jobs = _import_jobs(cfg, out, limits)
        else:
            task_def = task_spec(cfg.task)
            task = task_def.name
            # other tasks: the smallest network the task can evaluate (inputs + outputs)
            unpublished = {"start_seed": 0, "size": 10, "min_neurons": task_def.min_neurons}
            published = PUBLISHED.get(task, unpublished)
            start = published["start_seed"] if cfg.start_seed is None else int(cfg.start_seed)
            size_x = published["size"] if cfg.size_x is None else int(cfg.size_x)
            size_y = published["size"] if cfg.size_y is None else int(cfg.size_y)
            n_seeds = None if cfg.n_seeds is None else int(cfg.n_seeds)
            n_valid = None if cfg.n_valid is None else int(cfg.n_valid)
            if n_seeds is None and n_valid is None:
                n_seeds = DEFAULT_SEEDS
            spec = PoolSpec(
                task,
                start,
                n_seeds,
                size_x,
                size_y,
                int(cfg.growth_steps),
                int(cfg.morphogens),
                published["min_neurons"] if cfg.min_neurons is None else int(cfg.min_neurons),
                int(cfg.min_edges),
                int(cfg.episodes),
                int(cfg.chunk),
                n_valid,
            )
            limits.check_shape(spec.size_x, spec.size_y, spec.growth_steps)
            writer = PartWriter(out, POOL_SCHEMA, spec.settings())
            jobs = (
                [
                    (genome_chunk, (spec, first, min(first + spec.chunk, spec.n_seeds), limits))
                    for first in range(0, spec.n_seeds, spec.chunk)
                ]
                if spec.n_valid is None
                else None
            )
        writer.open()
        executor = make_executor(cfg.executor.kind, cfg.executor.workers, cfg.executor.address)
    except (ValueError, FileNotFoundError) as exc:
        raise UsageError(str(exc)) from None
    try:
        if jobs is None:
            _run_until_valid(writer, spec, executor, limits)
        else:
            _run_chunks(writer, jobs, executor, "pool")
    finally:
        executor.close()
    pool = read_parts(out, ["network_id", "stratum"])
    counts = pool["stratum"].value_counts().to_dict()
    summary: dict[str, Any] = {"networks": len(pool), "strata": counts}
    if not (cfg.control.enabled or cfg.input) and spec.n_valid is not None:
        summary["n_seeds"] = int(pool["network_id"].max()) + 1 if len(pool) else 0
    writer.finish(**summary)
    sampled = f" from {summary['n_seeds']} seeds" if "n_seeds" in summary else ""
    print(f"pool {out}: {len(pool)} networks{sampled}; strata {counts}")
    return 0


def _import_jobs(cfg: DictConfig, out: Path, limits: DevelopmentLimits):
    from .records import genome_of, read_records

    records = []
    for index, (line, record) in enumerate(read_records(cfg.input)):
        try:
            limits.check(genome_of(record))  # a bad line stops the import before any work
        except ValueError as exc:
            raise ValueError(f"{cfg.input} line {line}: {exc}") from None
        records.append((index, record))
    task = task_spec(cfg.task).name
    settings = {
        "kind": "import",
        "input": str(Path(cfg.input).resolve()),
        "task": task,
        "lines": len(records),
    }
    size = max(1, int(cfg.chunk) // 10)
    jobs = [
        (import_chunk, (task, records[i : i + size], limits)) for i in range(0, len(records), size)
    ]
    return PartWriter(out, POOL_SCHEMA, settings), jobs


def _control_jobs(cfg: DictConfig, out: Path):
    source_dir = Path(cfg.control.source_pool)
    manifest = read_manifest(source_dir)
    task = manifest["settings"]["task"]
    sources = read_parts(
        source_dir, ["network_id", "n_neurons", "n_edges", "stratum", "baseline_seeds"]
    )
    sources = sources[sources.stratum != "weak"].sort_values("network_id")
    kind = str(cfg.control.get("kind", "uniform"))
    if kind not in ("uniform", "matched"):
        raise ValueError(f"unknown control.kind {kind!r}; use uniform or matched")
    per_network = cfg.control.per_network
    per_network = (5 if kind == "uniform" else 10) if per_network is None else int(per_network)
    if per_network < 1:
        raise ValueError(f"control.per_network must be >= 1, got {per_network}")
    if kind == "matched":
        return _matched_jobs(cfg, out, source_dir, manifest, task, sources, per_network)
    # A graph with E < N - 1 edges cannot be weakly connected: no control can match it.
    unmatched = sources[sources.n_edges < sources.n_neurons - 1]
    if len(unmatched):
        print(
            f"control: {len(unmatched)} competent network(s) have too few edges to match "
            f"with a weakly connected graph; skipped: {unmatched.network_id.tolist()[:10]}",
            file=sys.stderr,
        )
        sources = sources[sources.n_edges >= sources.n_neurons - 1]
    if sources.empty:
        raise ValueError(f"{source_dir} has no competent (non-weak) networks to match")
    settings = {
        "kind": "control",
        "source": str(source_dir.resolve()),
        "source_fingerprint": manifest["fingerprint"],
        "task": task,
        "per_network": per_network,
        "seed": int(cfg.control.seed),
    }
    writer = PartWriter(out, POOL_SCHEMA, settings)
    records = sources.to_dict("records")
    size = max(1, int(cfg.chunk) // (10 * per_network))
    jobs = [
        (
            control_chunk,
            (task, per_network, int(cfg.control.seed), records[i : i + size]),
        )
        for i in range(0, len(records), size)
    ]
    return writer, jobs


def _matched_jobs(cfg, out, source_dir, manifest, task, sources, per_network):
    """The matched control (EXTENSIONS.md E4): the length and weight distributions come
    from the competent source networks, developed here (their grid positions)."""
    from ..evo.encodings.matched_control import length_distribution

    settings = manifest["settings"]
    if "size_x" not in settings:
        raise ValueError(f"{source_dir} does not record its grid (size_x, size_y)")
    grid = (int(settings["size_x"]), int(settings["size_y"]))
    if sources.empty:
        raise ValueError(f"{source_dir} has no competent (non-weak) networks to match")
    rows = read_parts(source_dir, ["network_id", "genome"]).set_index("network_id")
    nets = [network_of({"genome": rows.loc[i, "genome"]}, task) for i in sources.network_id]
    dist = length_distribution(nets)
    manifest_settings = {
        "kind": "control",
        "control_kind": "matched",
        "source": str(source_dir.resolve()),
        "source_fingerprint": manifest["fingerprint"],
        "task": task,
        "grid": list(grid),
        "per_network": per_network,
        "seed": int(cfg.control.seed),
    }
    writer = PartWriter(out, POOL_SCHEMA, manifest_settings)
    records = sources.to_dict("records")
    size = max(1, int(cfg.chunk) // (10 * per_network))
    jobs = [
        (matched_chunk, (task, per_network, int(cfg.control.seed), grid, dist.to_dict(),
                         records[i : i + size]))
        for i in range(0, len(records), size)
    ]  # fmt: skip
    return writer, jobs


def read_pool(directory: str | Path):
    read_manifest(directory)
    return read_parts(directory)
