"""DEAP's own algorithms on the DEAP-conventional toolbox (evo.deap_toolbox), on CartPole."""

import numpy as np
import pytest
from deap import algorithms, tools
from morphoplast.development import decode, encode
from morphoplast.evo.deap_toolbox import deap_toolbox, genome_of
from morphoplast.evo.fitness import FitnessTask, individual_fitness


def statistics():
    stats = tools.Statistics(lambda ind: ind.fitness.values[0])
    stats.register("max", np.max)
    stats.register("mean", np.mean)
    return stats


def ea_simple(seed: int, executor: str = "serial", **kw):
    toolbox = deap_toolbox("C", "cartpole", seed=seed, executor=executor, **kw)
    try:
        population = toolbox.population(n=8)
        hof = tools.HallOfFame(2)
        population, logbook = algorithms.eaSimple(
            population, toolbox, cxpb=0.6, mutpb=0.4, ngen=3, stats=statistics(),
            halloffame=hof, verbose=False,
        )  # fmt: skip
    finally:
        toolbox.executor.close()
    return toolbox, population, logbook, hof


def test_individuals_are_flat_gene_vectors_with_bounds():
    toolbox = deap_toolbox("C", "cartpole", seed=3)
    ind = toolbox.individual()
    assert isinstance(ind, list) and len(ind) == 56 and not ind.fitness.valid
    assert len(toolbox.low) == len(toolbox.up) == 56
    assert all(lo <= v <= up for v, lo, up in zip(ind, toolbox.low, toolbox.up, strict=True))
    assert toolbox.low[-2:] == [-0.5, 0.0] and toolbox.up[-2:] == [0.5, 0.1]
    assert len(deap_toolbox("A", "cartpole").individual()) == 54
    genome = decode(ind[:54])
    assert encode(genome).tolist() == pytest.approx(ind[:54], abs=0)
    # evaluate is the campaign's fitness of the decoded individual
    (fitness,) = toolbox.evaluate(ind)
    job = genome_of(toolbox, ind)
    assert fitness == individual_fitness(FitnessTask("cartpole"), job)["fitness"]


def test_ea_simple_runs_with_statistics_hall_of_fame_and_logbook():
    toolbox, population, logbook, hof = ea_simple(seed=11)
    assert len(population) == 8 and all(ind.fitness.valid for ind in population)
    assert logbook.select("gen") == [0, 1, 2, 3]
    assert logbook.select("nevals")[0] == 8
    best = max(logbook.select("max"))
    assert hof[0].fitness.values[0] == best > 0
    assert all(lo <= v <= up for v, lo, up in zip(hof[0], toolbox.low, toolbox.up, strict=True))


def test_a_run_is_a_function_of_its_seed_whatever_the_executor():
    _, _, serial_log, serial_hof = ea_simple(seed=5)
    _, _, pool_log, pool_hof = ea_simple(seed=5, executor="processes")
    _, _, other_log, _ = ea_simple(seed=6)
    assert serial_log.select("max") == pool_log.select("max")
    assert serial_log.select("mean") == pool_log.select("mean")
    assert list(serial_hof[0]) == list(pool_hof[0])
    assert serial_log.select("mean") != other_log.select("mean")


def test_ea_mu_plus_lambda_with_the_published_operators():
    toolbox = deap_toolbox("B", "cartpole", seed=2, operators="morphonas")
    population = toolbox.population(n=6)
    population, logbook = algorithms.eaMuPlusLambda(
        population, toolbox, mu=6, lambda_=8, cxpb=0.5, mutpb=0.5, ngen=2,
        stats=statistics(), verbose=False,
    )  # fmt: skip
    assert len(population) == 6 and logbook.select("gen") == [0, 1, 2]
    assert all(len(ind) == len(toolbox.low) == 54 or ind.fitness.valid for ind in population)
    # elitist: the best never gets worse
    maxima = logbook.select("max")
    assert maxima == sorted(maxima)


def test_nsga2_on_fitness_and_edge_count():
    toolbox = deap_toolbox("A", "cartpole", seed=4, objectives=("fitness", "edges"))
    population = toolbox.population(n=8)
    for ind, fit in zip(population, toolbox.map(toolbox.evaluate, population), strict=True):
        ind.fitness.values = fit
    population = toolbox.select(population, len(population))
    for _ in range(2):
        offspring = tools.selTournamentDCD(population, len(population))
        offspring = algorithms.varAnd(offspring, toolbox, cxpb=0.7, mutpb=0.3)
        invalid = [ind for ind in offspring if not ind.fitness.valid]
        for ind, fit in zip(invalid, toolbox.map(toolbox.evaluate, invalid), strict=True):
            ind.fitness.values = fit
        population = toolbox.select(population + offspring, 8)
    weights = population[0].fitness.weights
    assert weights == (1.0, -1.0)
    front = tools.sortNondominated(population, len(population), first_front_only=True)[0]
    assert front and all(len(ind.fitness.values) == 2 for ind in population)
    edges = {ind.fitness.values[1] for ind in population}
    assert all(float(e).is_integer() and e >= 0 for e in edges)


def test_bad_toolbox_arguments():
    with pytest.raises(ValueError, match="unknown objective"):
        deap_toolbox("A", "cartpole", objectives=("speed",))
    with pytest.raises(ValueError, match="unknown operators 'magic'"):
        deap_toolbox("A", "cartpole", operators="magic")
    with pytest.raises(ValueError, match="unknown condition 'Z'"):
        deap_toolbox("Z", "cartpole")
    with pytest.raises(ValueError, match="unknown task"):
        deap_toolbox("A", "pong")
