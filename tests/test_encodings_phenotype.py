"""Encodings -> the same Network record, scored by the same evaluator (EXTENSIONS.md E3)."""

import neat
import numpy as np
import pytest
from morphoplast.evaluation.evaluator import Episodes, Points, evaluate
from morphoplast.evo.conditions import make_condition
from morphoplast.evo.encodings import check_encoding
from morphoplast.evo.encodings.jobs import job_fitness
from morphoplast.evo.encodings.neat_ga import (
    NeatSettings,
    genome_from_dict,
    genome_to_dict,
    load_config,
)
from morphoplast.evo.encodings.phenotype import (
    cppn_plan,
    direct_network,
    direct_topology,
    hyperneat_network,
    neat_network,
    network_from_record,
    run_cppn,
    substrate,
)
from morphoplast.evo.fitness import FitnessTask


def node(bias=0.0, response=1.0, activation="tanh", aggregation="sum"):
    return {
        "bias": bias,
        "response": response,
        "activation": activation,
        "aggregation": aggregation,
        "time_constant": 1.0,
    }


def conn(weight, enabled=True, innovation=1):
    return {"weight": weight, "enabled": enabled, "innovation": innovation}


# CartPole: 4 input pins (-1..-4), outputs 0 and 1, one hidden node 5
NEAT_GENOME = {
    "key": 1,
    "fitness": None,
    "eta": 0.0,
    "decay": 0.0,
    "nodes": [[0, node()], [1, node()], [5, node()]],
    "connections": [
        [-1, 0, conn(0.5, innovation=1)],
        [-2, 5, conn(-1.2, innovation=2)],
        [5, 1, conn(0.7, innovation=3)],
        [1, 5, conn(0.3, innovation=4)],  # recurrent
        [-3, 1, conn(0.9, enabled=False, innovation=5)],  # disabled: not expressed
        [-4, 0, conn(2.0, innovation=6)],
        [0, 0, conn(-0.4, innovation=7)],  # self-loop
    ],
}


def gym_equal(net, task, seeds, points):
    episodes = Episodes(task, seeds)
    fast = evaluate(net, episodes, points)
    slow = evaluate(net, episodes, points, backend="gym")
    np.testing.assert_array_equal(fast.rewards, slow.rewards)
    return fast


def test_neat_genome_edge_list_and_io():
    net = neat_network(NEAT_GENOME, 4, 2)
    record = net.to_record()
    # ids: pins -1..-4 -> 1..4, hidden 5 -> 5, outputs 0, 1 -> 6, 7
    assert record["neuron_ids"] == [1, 2, 3, 4, 5, 6, 7]
    assert record["edges"] == [
        [1, 6, 0.5],
        [2, 5, -1.2],
        [4, 6, 2.0],
        [5, 7, 0.7],
        [6, 6, -0.4],
        [7, 5, 0.3],
    ]
    assert record["input_ids"] == [1, 2, 3, 4]
    assert record["output_ids"] == [6, 7]
    assert record["diameter"] == 2  # 2 -> 5 -> 7 is the longest shortest path
    back = network_from_record(record, 4, 2)
    assert back.to_record() == record


def test_neat_genome_rewards_equal_gym():
    net = neat_network(NEAT_GENOME, 4, 2)
    gym_equal(net, "cartpole", (42, 43, 44), Points.grid([0.0, -0.05], [0.0, 0.01]))


def test_neat_genome_json_round_trip_through_neat_python():
    config = load_config("neat", NeatSettings(), 4, 2, 10, make_condition("A", "cartpole"))
    genome = genome_from_dict(NEAT_GENOME, config.genome_config)
    assert isinstance(genome, neat.DefaultGenome)
    assert genome_to_dict(genome) == NEAT_GENOME
    # a genome neat-python itself made expresses all its enabled connections
    fresh = config.genome_type(7)
    config.genome_config.innovation_tracker = neat.innovation.InnovationTracker()
    fresh.configure_new(config.genome_config)
    net = neat_network(genome_to_dict(fresh), 4, 2)
    # full_direct on a recurrent genome: 4 x 2 input -> output, plus each output to itself
    assert net.n_edges == sum(c.enabled for c in fresh.connections.values()) == 10
    assert all(n.bias == 0.0 and n.response == 1.0 for n in fresh.nodes.values())


# CPPN: w = identity(x1) (the source's row coordinate) on a 3 x 3 grid
CPPN = {
    "nodes": [[0, node(activation="identity")]],
    "connections": [[-1, 0, conn(1.0)]],
}


def test_cppn_edge_list():
    plan = cppn_plan(CPPN)
    net = hyperneat_network(plan, 3, 3, 4, 2)
    # rows 0 and 2 (x1 = -1, +1) connect to every cell; row 1 (x1 = 0) is below 0.2
    expected = sorted(
        [s, t, -1.0 if s <= 3 else 1.0] for s in (1, 2, 3, 7, 8, 9) for t in range(1, 10)
    )
    record = net.to_record()
    assert record["neuron_ids"] == list(range(1, 10))
    assert record["edges"] == expected
    # section 3: every cell has in-degree 6, so inputs are the 4 smallest ids
    assert record["input_ids"] == [1, 2, 3, 4] and record["output_ids"] == [8, 9]
    gym_equal(net, "cartpole", (42, 43), Points.grid([0.0, 0.01], [0.0]))


def test_cppn_drops_cells_without_edges_and_thresholds_strictly():
    # w = 0.2 * x2 (x2 = the target row coordinate): |w| <= 0.2 everywhere, no edge
    cppn = {"nodes": [[0, node(activation="identity")]], "connections": [[-3, 0, conn(0.2)]]}
    net = hyperneat_network(cppn_plan(cppn), 3, 3, 4, 2)
    assert net.n_edges == 0 and net.n_neurons == 0
    # w = x2 (target row): only targets in rows 0 and 2; every source cell is kept
    cppn = {"nodes": [[0, node(activation="identity")]], "connections": [[-3, 0, conn(1.0)]]}
    net = hyperneat_network(cppn_plan(cppn), 3, 3, 4, 2)
    assert net.n_neurons == 9 and net.n_edges == 9 * 6


def test_vectorised_cppn_matches_neat_python():
    config = load_config("hyperneat", NeatSettings(), 4, 2, 10, make_condition("A", "cartpole"))
    config.genome_config.innovation_tracker = neat.innovation.InnovationTracker()
    import random

    random.seed(3)
    for key in range(5):
        g = config.genome_type(key)
        g.configure_new(config.genome_config)
        for _ in range(6):
            g.mutate(config.genome_config)
        ff = neat.nn.FeedForwardNetwork.create(g, config)
        plan = cppn_plan(genome_to_dict(g))
        _, _, coords = substrate(4, 4)
        q = np.array([[*coords[i], *coords[j], np.hypot(*(coords[i] - coords[j]))]
                      for i in range(16) for j in range(16)])  # fmt: skip
        ours = run_cppn(plan, q)[:, 0]
        theirs = np.array([ff.activate(list(row))[0] for row in q])
        np.testing.assert_allclose(ours, theirs, rtol=1e-12, atol=1e-12)


def test_direct_network_uses_section_3_io():
    source, target = direct_topology(8, 0.3, seed=5)
    assert len(source) == round(0.3 * 8 * 7) and not np.any(source == target)
    assert len(set(zip(source.tolist(), target.tolist(), strict=True))) == len(source)
    w = np.linspace(-1, 1, len(source))
    net = direct_network(8, source, target, w, 4, 2)
    assert net.output_ids == [7, 8]
    in_degree = np.bincount(target, minlength=9)[1:]
    assert net.input_ids == sorted(range(1, 9), key=lambda i: (in_degree[i - 1], i))[:4]
    gym_equal(net, "cartpole", (42,), Points.one(-0.02, 0.01))


def test_jobs_score_like_the_evaluator():
    task = FitnessTask("cartpole", (42, 43))
    net = neat_network(NEAT_GENOME, 4, 2)
    result = job_fitness(task, {"network": net.to_record(), "eta": 0.0, "decay": 0.0})
    ev = evaluate(net, task.episodes(), Points.one())
    assert result["fitness"] == float(ev.fitness("cartpole")[0])
    assert result["n_neurons"] == 7 and result["n_edges"] == 6


def test_unknown_encoding_lists_the_known_ones():
    with pytest.raises(ValueError, match="morphonas, neat, hyperneat, direct"):
        check_encoding("hyperneet")


def test_invalid_neat_config_names_the_field(tmp_path):
    cond = make_condition("A", "cartpole")
    good = tmp_path / "good.ini"
    from morphoplast.evo.encodings.neat_ga import config_text

    good.write_text(config_text(NeatSettings(), "neat", 4, 2, 10))
    load_config("neat", NeatSettings(config=str(good)), 4, 2, 10, cond)
    bad = tmp_path / "bad.ini"
    bad.write_text(good.read_text().replace("bias_mutate_rate = 0.0", "bias_mutate_rate = 0.7"))
    with pytest.raises(ValueError, match="bias_mutate_rate"):
        load_config("neat", NeatSettings(config=str(bad)), 4, 2, 10, cond)
    bad.write_text(good.read_text().replace("conn_add_prob = 0.5\n", ""))
    with pytest.raises(ValueError, match="conn_add_prob"):
        load_config("neat", NeatSettings(config=str(bad)), 4, 2, 10, cond)
    bad.write_text(good.read_text().replace("node_add_prob = 0.2", "node_add_prob = lots"))
    with pytest.raises(ValueError, match="node_add_prob"):
        load_config("neat", NeatSettings(config=str(bad)), 4, 2, 10, cond)
    bad.write_text(good.read_text().replace("num_inputs = 4", "num_inputs = 6"))
    with pytest.raises(ValueError, match="num_inputs"):
        load_config("neat", NeatSettings(config=str(bad)), 4, 2, 10, cond)
