"""NEAT and HyperNEAT campaigns through neat-python (EXTENSIONS.md E3).

neat-python does the speciation, crossover, mutation, stagnation and reproduction; this
module only drives its generation loop (as ``neat.Population.run`` does), evaluates each
generation as one batch of plain-dict jobs through the project's executors, and writes a
JSON checkpoint (not neat-python's pickle) after every evaluated generation: genomes (node
and connection genes with innovation numbers, eta, lambda, fitness), species (members,
representative, history), the species / genome / node indexers, the innovation tracker and
the state of Python's ``random`` (neat-python draws from the global generator). The loop
keeps its own copy of that state and installs it only around neat-python's calls, so
nothing else in the process (MLflow, executors) can shift the draws; a resumed run is
therefore the uninterrupted run, generation for generation.

* ``neat``: the controller is the genome (tanh, sum, bias 0, response 1, recurrent).
* ``hyperneat``: the genome is a CPPN (feed-forward) queried on the task's MorphoNAS grid.

Conditions: eta and lambda are two extra genes of :class:`DefaultGenome` (condition C):
initial U(range), each inherited from a random parent at crossover, and at mutation moved
by N(0, sigma) with probability 0.3 each, clipped (every NEAT child is mutated). A and B
fix them.
"""

from __future__ import annotations

import json
import random
import tempfile
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass
from itertools import count
from pathlib import Path
from typing import Any

import neat

from ...fileio import load_json_checkpoint, save_json_checkpoint
from ..algorithm import RunResult, generation_record
from ..conditions import Condition
from .common import (
    EncodedIndividual,
)
from .jobs import evaluate_jobs
from .phenotype import EXPRESSION_THRESHOLD, cppn_plan, neat_network

CHECKPOINT_FORMAT = "morphoplast-neat-checkpoint/1"
CPPN_INPUTS = 5  # x1, y1, x2, y2, distance


@dataclass(frozen=True)
class NeatSettings:
    """Our side of a generated neat-python config (``config``: a user's file instead)."""

    config: str | None = None
    compatibility_threshold: float = 3.0
    compatibility_disjoint_coefficient: float = 1.0
    compatibility_weight_coefficient: float = 0.5
    conn_add_prob: float = 0.5
    conn_delete_prob: float = 0.2
    node_add_prob: float = 0.2
    node_delete_prob: float = 0.1
    weight_init_stdev: float = 1.0
    weight_max_value: float = 5.0
    weight_mutate_rate: float = 0.8
    weight_mutate_power: float = 0.5
    weight_replace_rate: float = 0.1
    enabled_mutate_rate: float = 0.01
    initial_connection: str = "full_direct"
    max_stagnation: int = 15
    species_elitism: int = 2
    elitism: int = 2
    survival_threshold: float = 0.2
    # HyperNEAT only: the CPPN's node functions and the expression threshold
    cppn_activations: str = "tanh sin gauss sigmoid identity abs"
    threshold: float = EXPRESSION_THRESHOLD


def config_text(
    s: NeatSettings, kind: str, num_inputs: int, num_outputs: int, pop_size: int
) -> str:
    """A neat-python config generated from ours. ``neat``: the E3 controller genome;
    ``hyperneat``: a CPPN with evolving biases and activations."""
    if kind == "neat":
        node = """feed_forward = False
activation_default = tanh
activation_mutate_rate = 0.0
activation_options = tanh
aggregation_default = sum
aggregation_mutate_rate = 0.0
aggregation_options = sum
bias_init_mean = 0.0
bias_init_stdev = 0.0
bias_max_value = 0.0
bias_min_value = 0.0
bias_mutate_power = 0.0
bias_mutate_rate = 0.0
bias_replace_rate = 0.0
"""
    else:
        node = f"""feed_forward = True
activation_default = tanh
activation_mutate_rate = 0.1
activation_options = {s.cppn_activations}
aggregation_default = sum
aggregation_mutate_rate = 0.0
aggregation_options = sum
bias_init_mean = 0.0
bias_init_stdev = 1.0
bias_max_value = {s.weight_max_value}
bias_min_value = {-s.weight_max_value}
bias_mutate_power = {s.weight_mutate_power}
bias_mutate_rate = 0.7
bias_replace_rate = 0.1
"""
    return f"""[NEAT]
fitness_criterion = max
fitness_threshold = 1e300
no_fitness_termination = True
pop_size = {pop_size}
reset_on_extinction = True

[DefaultGenome]
num_inputs = {num_inputs}
num_outputs = {num_outputs}
num_hidden = 0
{node}response_init_mean = 1.0
response_init_stdev = 0.0
response_max_value = 1.0
response_min_value = 1.0
response_mutate_power = 0.0
response_mutate_rate = 0.0
response_replace_rate = 0.0
weight_init_mean = 0.0
weight_init_stdev = {s.weight_init_stdev}
weight_max_value = {s.weight_max_value}
weight_min_value = {-s.weight_max_value}
weight_mutate_power = {s.weight_mutate_power}
weight_mutate_rate = {s.weight_mutate_rate}
weight_replace_rate = {s.weight_replace_rate}
enabled_default = True
enabled_mutate_rate = {s.enabled_mutate_rate}
compatibility_disjoint_coefficient = {s.compatibility_disjoint_coefficient}
compatibility_weight_coefficient = {s.compatibility_weight_coefficient}
conn_add_prob = {s.conn_add_prob}
conn_delete_prob = {s.conn_delete_prob}
node_add_prob = {s.node_add_prob}
node_delete_prob = {s.node_delete_prob}
initial_connection = {s.initial_connection}

[DefaultSpeciesSet]
compatibility_threshold = {s.compatibility_threshold}

[DefaultStagnation]
species_fitness_func = max
max_stagnation = {s.max_stagnation}
species_elitism = {s.species_elitism}

[DefaultReproduction]
elitism = {s.elitism}
survival_threshold = {s.survival_threshold}
min_species_size = 1
"""


class DefaultGenome(neat.DefaultGenome):
    """neat-python's genome plus the plasticity genes eta and lambda (``decay``).

    Named ``DefaultGenome`` so that a neat-python config's ``[DefaultGenome]`` section
    configures it. Draws from Python's ``random`` as neat-python does."""

    def __init__(self, key):
        super().__init__(key)
        self.eta = 0.0
        self.decay = 0.0

    def configure_new(self, config):
        super().configure_new(config)
        c: Condition = config.plasticity
        if c.evolved:
            self.eta = random.uniform(*c.eta_range)
            self.decay = random.uniform(*c.decay_range)
        else:
            self.eta, self.decay = c.eta, c.decay

    def configure_crossover(self, genome1, genome2, config):
        super().configure_crossover(genome1, genome2, config)
        c: Condition = config.plasticity
        if c.evolved:
            self.eta = (genome1 if random.random() < 0.5 else genome2).eta
            self.decay = (genome1 if random.random() < 0.5 else genome2).decay
        else:
            self.eta, self.decay = c.eta, c.decay

    def mutate(self, config):
        super().mutate(config)
        c: Condition = config.plasticity
        if c.evolved:
            if random.random() < c.gene_mutation_rate:
                self.eta = _clip(self.eta + random.gauss(0.0, c.eta_sigma), c.eta_range)
            if random.random() < c.gene_mutation_rate:
                self.decay = _clip(self.decay + random.gauss(0.0, c.decay_sigma), c.decay_range)


def _clip(v: float, bounds) -> float:
    return float(min(max(v, bounds[0]), bounds[1]))


def _fixed(section: str, name: str, value, expected, why: str) -> None:
    if value != expected:
        raise ValueError(f"[{section}] {name} = {value!r}: must be {expected!r} ({why})")


def load_config(
    kind: str,
    settings: NeatSettings,
    num_inputs: int,
    num_outputs: int,
    pop_size: int,
    condition: Condition,
) -> neat.Config:
    """The neat-python config of a run: ``settings.config`` (a user's file) or one
    generated from ``settings``; checked against E3 (``num_inputs`` / ``num_outputs`` are
    the task's; a HyperNEAT CPPN has 5 inputs and 1 output whatever the task). Errors are
    ValueErrors naming the file and the field."""
    if settings.config:
        path = Path(settings.config)
        if not path.is_file():
            raise ValueError(f"neat.config: no such file {path}")
        text = path.read_text()
        where = f"neat config {path}"
    else:
        n_in, n_out = (num_inputs, num_outputs) if kind == "neat" else (CPPN_INPUTS, 1)
        text = config_text(settings, kind, n_in, n_out, pop_size)
        where = "generated neat config"
    with tempfile.TemporaryDirectory() as tmp:
        file = Path(tmp) / "neat.ini"
        file.write_text(text)
        try:
            config = neat.Config(
                DefaultGenome,
                neat.DefaultReproduction,
                neat.DefaultSpeciesSet,
                neat.DefaultStagnation,
                str(file),
            )
        except Exception as exc:  # neat-python raises bare Exception / RuntimeError / ...
            message = " ".join(str(exc).split())
            raise ValueError(f"{where}: {type(exc).__name__}: {message}") from None
    g = config.genome_config
    expected_inputs = num_inputs if kind == "neat" else CPPN_INPUTS
    expected_outputs = num_outputs if kind == "neat" else 1
    try:
        _fixed("NEAT", "pop_size", config.pop_size, pop_size, "ga.population")
        why_in = "the task's observation size" if kind == "neat" else "x1, y1, x2, y2, d"
        why_out = "the task's actions" if kind == "neat" else "one weight"
        _fixed("DefaultGenome", "num_inputs", g.num_inputs, expected_inputs, why_in)
        _fixed("DefaultGenome", "num_outputs", g.num_outputs, expected_outputs, why_out)
        if kind == "neat":
            why = "E3: activation tanh, aggregation sum, bias 0, response 1, recurrent"
            _fixed("DefaultGenome", "feed_forward", g.feed_forward, False, why)
            _fixed("DefaultGenome", "activation_default", g.activation_default, "tanh", why)
            _fixed("DefaultGenome", "activation_options", g.activation_options, ["tanh"], why)
            _fixed("DefaultGenome", "aggregation_default", g.aggregation_default, "sum", why)
            _fixed("DefaultGenome", "aggregation_options", g.aggregation_options, ["sum"], why)
            for attr, value in (("bias", 0.0), ("response", 1.0)):
                _fixed("DefaultGenome", f"{attr}_init_mean", getattr(g, f"{attr}_init_mean"),
                       value, why)  # fmt: skip
                for p in ("init_stdev", "mutate_rate", "replace_rate"):
                    _fixed("DefaultGenome", f"{attr}_{p}", getattr(g, f"{attr}_{p}"), 0.0, why)
        else:
            _fixed("DefaultGenome", "feed_forward", g.feed_forward, True, "a CPPN")
            from .phenotype import ACTIVATIONS, AGGREGATIONS

            for name in g.activation_options:
                if name not in ACTIVATIONS:
                    raise ValueError(
                        f"[DefaultGenome] activation_options: {name!r} is not supported for "
                        f"CPPNs; use {', '.join(ACTIVATIONS)}"
                    )
            for name in g.aggregation_options:
                if name not in AGGREGATIONS:
                    raise ValueError(
                        f"[DefaultGenome] aggregation_options: {name!r} is not supported; "
                        f"use {', '.join(AGGREGATIONS)}"
                    )
    except ValueError as exc:
        raise ValueError(f"{where}: {exc}") from None
    config.no_fitness_termination = True
    g.plasticity = condition
    return config


# -- genomes as JSON ------------------------------------------------------------------------
def genome_to_dict(genome) -> dict[str, Any]:
    """Node and connection genes (in the genome's own order), eta, lambda and fitness."""
    nodes = [
        [k, {a.name: getattr(ng, a.name) for a in ng._gene_attributes}]
        for k, ng in genome.nodes.items()
    ]
    connections = [
        [k[0], k[1], {"innovation": cg.innovation}
         | {a.name: getattr(cg, a.name) for a in cg._gene_attributes}]
        for k, cg in genome.connections.items()
    ]  # fmt: skip
    return {
        "key": genome.key,
        "fitness": genome.fitness,
        "eta": genome.eta,
        "decay": genome.decay,
        "nodes": nodes,
        "connections": connections,
    }


def genome_from_dict(data: dict[str, Any], genome_config) -> DefaultGenome:
    genome = DefaultGenome(int(data["key"]))
    for k, attrs in data["nodes"]:
        ng = genome_config.node_gene_type(int(k))
        for name, value in attrs.items():
            setattr(ng, name, value)
        genome.nodes[int(k)] = ng
    for a, b, attrs in data["connections"]:
        key = (int(a), int(b))
        cg = genome_config.connection_gene_type(key, innovation=attrs["innovation"])
        for name, value in attrs.items():
            if name != "innovation":
                setattr(cg, name, value)
        genome.connections[key] = cg
    genome.fitness = data["fitness"]
    genome.eta, genome.decay = float(data["eta"]), float(data["decay"])
    return genome


def _peek(counter) -> tuple[int, Any]:
    """The next value of an ``itertools.count`` and a fresh counter that still yields it."""
    value = next(counter)
    return value, count(value)


def _random_state_to_json(state) -> list:
    version, internal, gauss_next = state
    return [version, list(internal), gauss_next]


def _random_state_from_json(data) -> tuple:
    version, internal, gauss_next = data
    return (version, tuple(internal), gauss_next)


# -- the run --------------------------------------------------------------------------------
@dataclass(frozen=True)
class NeatRunSpec:
    """What a NEAT / HyperNEAT run depends on besides the task and condition."""

    kind: str  # neat | hyperneat
    settings: NeatSettings
    generations: int
    population: int
    substrate: tuple[int, int] = (10, 10)  # HyperNEAT: the task's MorphoNAS grid


class NeatRun:
    """neat-python's state for one run, stepped one generation at a time."""

    def __init__(self, config: neat.Config, spec: NeatRunSpec):
        self.config = config
        self.spec = spec
        self.reporters = neat.reporting.ReporterSet()
        stagnation = config.stagnation_type(config.stagnation_config, self.reporters)
        self.reproduction = config.reproduction_type(
            config.reproduction_config, self.reporters, stagnation
        )
        self.species = config.species_set_type(config.species_set_config, self.reporters)
        self.population: dict = {}
        self.random_state = None

    # neat-python draws from the global ``random``: install our state around its calls
    def _draw(self, fn: Callable[[], Any]) -> Any:
        outer = random.getstate()
        random.setstate(self.random_state)
        try:
            return fn()
        finally:
            self.random_state = random.getstate()
            random.setstate(outer)

    def start(self, seed: int) -> None:
        outer = random.getstate()
        random.seed(seed)
        self.random_state = random.getstate()
        random.setstate(outer)

        def create():
            self.population = self.reproduction.create_new(
                self.config.genome_type, self.config.genome_config, self.config.pop_size
            )
            self.species.speciate(self.config, self.population, 0)

        self._draw(create)

    def breed(self, generation: int) -> None:
        """The next population from the evaluated one of ``generation`` (as
        ``neat.Population.run``: reproduce, reset on extinction, speciate)."""

        def step():
            config = self.config
            self.population = self.reproduction.reproduce(
                config, self.species, config.pop_size, generation
            )
            if not self.species.species:  # complete extinction
                self.population = self.reproduction.create_new(
                    config.genome_type, config.genome_config, config.pop_size
                )
            self.species.speciate(config, self.population, generation)

        self._draw(step)

    def job(self, genome) -> dict[str, Any]:
        data = genome_to_dict(genome)
        g = self.config.genome_config
        if self.spec.kind == "neat":
            record = neat_network(data, g.num_inputs, g.num_outputs).to_record()
            return {"network": record, "eta": genome.eta, "decay": genome.decay}
        return {
            "cppn": cppn_plan(data, g.num_inputs, g.num_outputs),
            "substrate": list(self.spec.substrate),
            "threshold": self.spec.settings.threshold,
            "eta": genome.eta,
            "decay": genome.decay,
        }

    # -- JSON state ---------------------------------------------------------------------
    def state(self) -> dict[str, Any]:
        g = self.config.genome_config
        next_genome, self.reproduction.genome_indexer = _peek(self.reproduction.genome_indexer)
        next_species, self.species.indexer = _peek(self.species.indexer)
        next_node = None
        if g.node_indexer is not None:
            next_node, g.node_indexer = _peek(g.node_indexer)
        tracker = self.reproduction.innovation_tracker
        species = []
        for sid, s in self.species.species.items():
            rep = s.representative
            species.append({
                "key": sid, "created": s.created, "last_improved": s.last_improved,
                "representative": rep.key if self.population.get(rep.key) is rep
                else genome_to_dict(rep),
                "members": list(s.members), "fitness": s.fitness,
                "adjusted_fitness": s.adjusted_fitness, "fitness_history": s.fitness_history,
            })  # fmt: skip
        return {
            "population": [genome_to_dict(genome) for genome in self.population.values()],
            "species": species,
            "next_species_key": next_species,
            "next_genome_key": next_genome,
            "next_node_key": next_node,
            "innovation": {
                "global_counter": tracker.global_counter,
                "generation_innovations": [
                    [list(k), v] for k, v in tracker.generation_innovations.items()
                ],
            },
            "random_state": _random_state_to_json(self.random_state),
        }

    def restore(self, state: dict[str, Any]) -> None:
        g = self.config.genome_config
        self.population = {}
        for data in state["population"]:
            genome = genome_from_dict(data, g)
            self.population[genome.key] = genome
        self.species.species = {}
        self.species.genome_to_species = {}
        for sd in state["species"]:
            s = neat.species.Species(sd["key"], sd["created"])
            s.last_improved = sd["last_improved"]
            rep = sd["representative"]
            s.representative = (
                self.population[rep] if isinstance(rep, int) else genome_from_dict(rep, g)
            )
            s.members = {gid: self.population[gid] for gid in sd["members"]}
            s.fitness = sd["fitness"]
            s.adjusted_fitness = sd["adjusted_fitness"]
            s.fitness_history = list(sd["fitness_history"])
            self.species.species[s.key] = s
            for gid in sd["members"]:
                self.species.genome_to_species[gid] = s.key
        self.species.indexer = count(state["next_species_key"])
        self.reproduction.genome_indexer = count(state["next_genome_key"])
        g.node_indexer = None if state["next_node_key"] is None else count(state["next_node_key"])
        tracker = self.reproduction.innovation_tracker
        tracker.global_counter = state["innovation"]["global_counter"]
        tracker.generation_innovations = {
            tuple(k): v for k, v in state["innovation"]["generation_innovations"]
        }
        g.innovation_tracker = tracker
        self.random_state = _random_state_from_json(state["random_state"])


def run_neat(
    config: neat.Config,
    spec: NeatRunSpec,
    run_seed: int,
    evaluate_many,
    checkpoint: Path,
    on_generation: Callable[[dict, list], None] | None = None,
    identity: dict | None = None,
) -> RunResult:
    """Evolve ``spec.generations`` generations after the initial one, checkpointing each
    evaluated generation; resumes from ``checkpoint`` if it exists."""
    identity = json.loads(
        json.dumps({"run_seed": run_seed, "spec": asdict(spec)} | (identity or {}))
    )
    run = NeatRun(config, spec)
    saved = load_json_checkpoint(checkpoint, CHECKPOINT_FORMAT, identity)
    if saved is None:
        history, cache = [], {}
        run.start(run_seed)
        start = 0
    else:
        history, cache = saved["history"], saved["cache"]
        run.restore(saved["state"])
        start = saved["generation"] + 1
    results: list[dict] = saved["results"] if saved else []
    for generation in range(start, spec.generations + 1):
        if generation > 0:
            run.breed(generation - 1)
        genomes = list(run.population.values())
        t0 = time.perf_counter()
        results, n_evaluated = evaluate_jobs([run.job(g) for g in genomes], evaluate_many, cache)
        for genome, result in zip(genomes, results, strict=True):
            genome.fitness = result["fitness"]
        stats = generation_record(
            generation, results, [g.eta for g in genomes], [g.decay for g in genomes],
            n_evaluated, time.perf_counter() - t0, species=len(run.species.species),
        )  # fmt: skip
        history.append(stats)
        save_json_checkpoint(
            checkpoint,
            {
                "format": CHECKPOINT_FORMAT, "identity": identity, "generation": generation,
                "state": run.state(), "results": results, "history": history, "cache": cache,
            },
        )  # fmt: skip
        if on_generation is not None:
            on_generation(stats, genomes)
    genomes = list(run.population.values())
    population = [
        EncodedIndividual(spec.kind, genome_to_dict(g), g.eta, g.decay, r)
        for g, r in zip(genomes, results, strict=True)
    ]
    best = max(population, key=lambda ind: ind.fitness.values[0])  # first of the best
    return RunResult(population, history, best)
