"""The GA loop against the published runs, generation by generation (GA_EXACT.md).

Each run is built from the campaign presets exactly as ``morphoplast campaign`` builds it
(defaults only: the default reproduces the published runs) and compared with
``../shared/golden/ga_runs/ga_generations.jsonl.gz`` field by field. CI runs prefixes
of a few runs; ``--full-golden`` runs every published run through generation 200.
"""

import json
from functools import partial
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest
from golden import GOLDEN_DIR, load_golden
from morphoplast.development import Genome, grow_network, random_genome
from morphoplast.development.variation import crossover, mutate
from morphoplast.evaluation.controller import dense_weights, matvec_tanh_numpy
from morphoplast.evo import ranking
from morphoplast.evo.algorithm import GASettings, evaluate_population, run_ga
from morphoplast.evo.executors import make_executor
from morphoplast.evo.fitness import individual_fitness
from morphoplast.evo.ranking import TIE_CASES, rank
from morphoplast.evo.simd_argsort import simd_argsort
from morphoplast.evo.toolbox import make_individual, make_toolbox
from morphoplast.runs.campaign import campaign_specs
from morphoplast.runs.cli import compose

RECORD_FIELDS = (
    "best_fitness",
    "mean_fitness",
    "median_fitness",
    "std_fitness",
    "viable",
    "best_eta",
    "best_decay",
    "mean_eta",
    "std_eta",
    "mean_decay",
    "std_decay",
)
PRESETS = {"cartpole": "cartpole", "acrobot": "acrobot", "acrobot_ns": "acrobot_ns"}
PUBLISHED_RUNS = [
    *(("cartpole", c, r) for c in "ABC" for r in range(5)),
    *((t, "C", r) for t in ("acrobot", "acrobot_ns") for r in range(2)),
]


def published(task: str, condition: str, run: int) -> list[dict]:
    records = [
        r
        for r in load_golden("ga_runs/ga_generations")
        if (r["task"], r["condition"], r["run"]) == (task, condition, run)
    ]
    assert [r["generation"] for r in records] == list(range(201)), (task, condition, run)
    return records


def reproduce(
    task: str, condition: str, run: int, generations: int, out: Path, on_generation=None, **ga
) -> list:
    overrides = [
        f"campaign={PRESETS[task]}",
        f"conditions=[{condition}]",
        f"seeds=[{1000 + run}]",
        f"ga.generations={generations}",
        *(f"ga.{k}={v}" for k, v in ga.items()),
    ]
    (spec,) = campaign_specs(compose("campaign", overrides))
    executor = make_executor("processes", workers=2)
    try:
        result = run_ga(
            make_toolbox(spec.condition, spec.shape, spec.operators),
            spec.ga,
            spec.seed,
            partial(executor.map, partial(individual_fitness, spec.task)),
            out / "checkpoint.json",
            on_generation,
        )
    finally:
        executor.close()
    return result.history


def first_difference(history: list[dict], records: list[dict]) -> tuple | None:
    for ours, theirs in zip(history, records, strict=False):
        for field in RECORD_FIELDS:
            if not ours[field] == pytest.approx(theirs[field], rel=0, abs=1e-12):
                return ours["generation"], field, ours[field], theirs[field]
    return None


@pytest.mark.parametrize(
    ("task", "condition", "run", "generations"),
    [("cartpole", "C", 0, 30), ("cartpole", "A", 1, 10), ("acrobot_ns", "C", 0, 3)],
)
def test_published_runs_reproduced_generation_by_generation(
    tmp_path, task, condition, run, generations
):
    history = reproduce(task, condition, run, generations, tmp_path)
    assert len(history) == generations + 1
    assert first_difference(history, published(task, condition, run)) is None


PROMOTED_GENERATIONS = {("cartpole", "C", 2): [6, 7, 17, 20, 42, 82, 85, 161, 176]}
"""Where a published record's mean and SD of fitness (only) come from NumPy 2's float64
promotion of mutated genes in the published code (README; the test below proves the
first); every other field of those runs, and every field of the others, is exact."""


@pytest.mark.full_golden
@pytest.mark.parametrize(("task", "condition", "run"), PUBLISHED_RUNS)
def test_every_published_run_reproduced_through_generation_200(tmp_path, task, condition, run):
    records = published(task, condition, run)
    assert not any(r["after_resume"] for r in records)  # none of these was resumed
    history = reproduce(task, condition, run, 200, tmp_path)
    promoted = PROMOTED_GENERATIONS.get((task, condition, run), [])
    differing = [
        ours["generation"]
        for ours, theirs in zip(history, records, strict=True)
        if ours["mean_fitness"] != pytest.approx(theirs["mean_fitness"], rel=0, abs=1e-12)
    ]
    assert differing == promoted
    for gen in promoted:
        history[gen]["mean_fitness"] = records[gen]["mean_fitness"]
        history[gen]["std_fitness"] = records[gen]["std_fitness"]
    assert first_difference(history, records) is None


def promoted_fitness(individual: dict, episodes=range(42, 62)) -> float:
    """CartPole fitness as the published code computed it when eta or lambda is a
    ``numpy.float64`` (a gene mutated through ``numpy.clip``): NumPy 2 (NEP 50) then
    promotes ``(1 - lambda) * p + eta * h`` to float64, so p and delta are float64 and the
    float32 weights are updated in place (``w += delta``)."""
    net = grow_network(Genome.from_dict(individual["genome"]), 4, 2)
    eta, lam = np.float64(individual["eta"]), np.float64(individual["decay"])
    env = gym.make("CartPole-v1")
    total = 0
    for seed in episodes:
        w = net.weight.astype(np.float32)
        p = np.zeros(net.n_edges, dtype=np.float32)
        x = np.zeros(net.n_neurons, dtype=np.float32)
        obs, _ = env.reset(seed=seed)
        done = False
        while not done:
            x[net.inputs] = obs
            W = dense_weights(net.n_neurons, net.post, net.pre, w)
            h = np.zeros(net.n_edges, dtype=np.float32)
            for _ in range(net.thinking_steps):
                y = matvec_tanh_numpy(W, x)
                h += y[net.post] * x[net.pre]
                x = y
            obs, reward, terminated, truncated, _ = env.step(int(np.argmax(x[net.outputs])))
            total += reward
            done = terminated or truncated
            p_new = (1 - lam) * p + eta * h
            w += p_new - p
            p = p_new
    return total / len(episodes) / 500


def test_cartpole_C_run_002_differs_by_numpy_2_promotion_in_the_published_code(tmp_path):
    """The one published run not reproduced (README): generation 6's mean fitness differs
    through one individual, whose lambda was just mutated (a numpy.float64); computed with
    NumPy 2's float64 promotion it gets the published fitness, and the published mean,
    median and SD follow exactly."""
    populations = {}
    history = reproduce(
        "cartpole",
        "C",
        2,
        6,
        tmp_path,
        lambda stats, pop: populations.update({stats["generation"]: pop}),
    )
    records = published("cartpole", "C", 2)
    assert first_difference(history, records)[:2] == (6, "mean_fitness")
    population = populations[6]
    fitness = np.array([ind.fitness.values[0] for ind in population])
    odd = population[47]
    assert (round(odd.eta, 4), round(odd.decay, 5)) == (0.3968, 0.06494)
    assert fitness[47] == pytest.approx(0.2634, abs=1e-12)
    fitness[47] = promoted_fitness(odd.to_dict())
    assert fitness[47] == pytest.approx(0.2627, abs=1e-12)
    assert np.mean(fitness) == pytest.approx(records[6]["mean_fitness"], abs=1e-12)
    assert np.std(fitness) == pytest.approx(records[6]["std_fitness"], abs=1e-12)
    assert np.median(fitness) == records[6]["median_fitness"]


def test_tie_order_matters_for_the_published_runs(tmp_path):
    """With a stable sort the published CartPole C run 000 is lost by generation 30."""
    history = reproduce("cartpole", "C", 0, 30, tmp_path, ties="stable")
    assert first_difference(history, published("cartpole", "C", 0)) is not None


# -- ranking -----------------------------------------------------------------------------
def test_packaged_tie_cases_are_the_published_ones():
    golden = GOLDEN_DIR / "ga_runs" / "argsort_ties.json"
    if not golden.is_file():
        pytest.fail(f"golden data missing: {golden}")
    assert json.loads(TIE_CASES.read_text())["cases"] == json.loads(golden.read_text())["cases"]


def test_reference_ranking_gives_the_published_tie_order():
    for case in json.loads(TIE_CASES.read_text())["cases"]:
        assert rank(case["fitness"], "reference").tolist() == case["ranking"], case["name"]


def test_reference_ranking_falls_back_to_the_emulation_or_refuses(monkeypatch):
    """Where numpy's argsort lacks the published order, the emulation ranks; if nothing
    gives it, ties=reference refuses instead of ranking differently."""
    stable = partial(np.argsort, kind="stable")
    f = json.loads(TIE_CASES.read_text())["cases"][1]["fitness"]
    monkeypatch.setattr(ranking, "ARGSORTS", (stable, simd_argsort))
    ranking.reference_argsort_function.cache_clear()
    assert ranking.reference_argsort_function() is simd_argsort
    assert rank(f).tolist() == np.argsort(f)[::-1].tolist()
    monkeypatch.setattr(ranking, "ARGSORTS", (stable,))
    ranking.reference_argsort_function.cache_clear()
    with pytest.raises(ranking.TieOrderUnavailable, match="use ga.ties=stable or ga.ties=random"):
        rank(f)
    monkeypatch.undo()
    ranking.reference_argsort_function.cache_clear()


def test_stable_and_random_rankings():
    f = np.array([0.5, 1.0, 1.0, 0.0, 1.0, 0.5])
    assert rank(f, "stable").tolist() == [1, 2, 4, 0, 5, 3]
    orders = {tuple(rank(f, "random", np.random.default_rng(s))) for s in range(40)}
    assert all(sorted(o[:3]) == [1, 2, 4] and sorted(o[3:5]) == [0, 5] for o in orders)
    assert len(orders) > 6  # ties really are shuffled
    assert rank(f, "random", np.random.default_rng(3)).tolist() == (
        rank(f, "random", np.random.default_rng(3)).tolist()
    )
    with pytest.raises(ValueError, match="unknown tie order 'alphabetic'"):
        rank(f, "alphabetic")
    with pytest.raises(ValueError, match="ga.ties must be one of reference, stable, random"):
        GASettings(ties="sorted")


def test_ga_ties_option_reaches_the_run(tmp_path):
    overrides = ["campaign=demo", "conditions=[C]", "seeds=[3]", "ga.ties=random"]
    (spec,) = campaign_specs(compose("campaign", overrides))
    assert spec.ga.ties == "random" and spec.params()["ga.ties"] == "random"


# -- operators' draws (GA_EXACT.md sections 1, 7) ------------------------------------------
def test_two_way_choices_draw_bounded_integers_not_coins():
    """A size mutation is axis = integers(0, 2), sign = integers(0, 2) (index 0 = -1)."""
    g = random_genome(1, 10, 10)
    for seed in range(200):
        rng = np.random.default_rng(seed)
        replay = np.random.default_rng(seed)
        child = mutate(g, rng)
        cdf = np.cumsum([0.15, 0.15, 0.45, 0.1, 0.15])
        kind = int(np.searchsorted(cdf, replay.random(), "right"))
        if kind != 0:
            continue
        axis, sign = ("size_x", "size_y")[replay.integers(0, 2)], (-1, 1)[replay.integers(0, 2)]
        assert getattr(child, axis) == getattr(g, axis) + sign
        assert rng.random() == replay.random()  # the same number of draws was made


def test_crossover_of_unequal_morphogen_counts_draws_the_donor_first():
    a, b = random_genome(1, 10, 10, num_morphogens=3), random_genome(2, 12, 14, num_morphogens=4)
    for seed in range(20):
        replay = np.random.default_rng(seed)
        donor = a if replay.random() < 0.5 else b
        child = crossover(a, b, np.random.default_rng(seed))
        assert child.num_morphogens == donor.num_morphogens
        np.testing.assert_array_equal(child.diffusion_patterns, donor.diffusion_patterns)
        picks = [replay.random() < 0.5 for _ in range(12)]
        assert child.max_axon_length == (a if picks[7] else b).max_axon_length


# -- the reference's cache -----------------------------------------------------------------
def test_cache_collisions_keep_the_published_semantics():
    """Two individuals whose float genes are equal as float32 share a cache key: within a
    generation each is evaluated on its own genome; later look-ups get the last stored."""
    g = random_genome(5, 10, 10)
    twin = g.replace(diffusion_rate=float(np.nextafter(g.diffusion_rate, 1.0)))
    first, second = make_individual(g, 0.1, 0.01), make_individual(twin, 0.1 + 1e-10, 0.01)
    assert first.key() != second.key() and first.cache_key() == second.cache_key()
    calls = []

    def evaluate_many(items):
        calls.append(len(items))
        return [{"fitness": 0.25 + k} for k in range(len(items))]

    cache: dict = {}
    assert evaluate_population([first, second], evaluate_many, cache) == 2
    assert [first.fitness.values[0], second.fitness.values[0]] == [0.25, 1.25]
    later = make_individual(g, 0.1, 0.01)
    assert evaluate_population([later], evaluate_many, cache) == 0
    assert later.fitness.values[0] == 1.25 and calls == [2]
