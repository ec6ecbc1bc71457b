"""Development limits: a genome too big to develop (grid cells, growth steps) is an error
line in place, the others develop; the limits are configurable and leave GA genomes valid."""

import json

import pytest
from morphoplast.development import Genome, grow_network, random_genome
from morphoplast.development.grow import (
    DEFAULT_LIMITS,
    DevelopmentLimitError,
    DevelopmentLimits,
    GridState,
    develop,
)
from morphoplast.development.reference import develop_reference
from morphoplast.runs import develop as develop_module
from morphoplast.runs.cli import compose, main

GOOD = random_genome(3_000_005)
HUGE_GRID = GOOD.replace(size_x=100_000, size_y=100_000)
ENDLESS = GOOD.replace(max_growth_steps=10**12)


def _write(path, genomes):
    path.write_text("".join(json.dumps(g.to_dict()) + "\n" for g in genomes))
    return path


def _lines(path):
    return [json.loads(line) for line in path.read_text().splitlines()]


def test_develop_turns_over_limit_genomes_into_error_lines(tmp_path, capsys):
    src = _write(tmp_path / "in.jsonl", [GOOD, HUGE_GRID, ENDLESS, GOOD])
    out = tmp_path / "out.jsonl"
    assert main(["develop", f"input={src}", f"out={out}"]) == 1
    rows = _lines(out)
    assert len(rows) == 4
    expected = grow_network(GOOD, 4, 2, dominant=True).to_record()  # develop's records
    assert rows[0] == expected and rows[3] == expected
    assert rows[1]["line"] == 2 and "100000 x 100000 grid" in rows[1]["error"]
    assert "limits.max_cells = 250000" in rows[1]["error"]
    assert rows[2]["line"] == 3 and "'max_growth_steps': 1000000000000" in rows[2]["error"]
    assert "limits.max_growth_steps = 10000" in rows[2]["error"]
    assert "2 of 4 input line(s) failed" in capsys.readouterr().err


def test_evaluate_turns_over_limit_genomes_into_error_lines(tmp_path):
    src = _write(tmp_path / "in.jsonl", [HUGE_GRID, GOOD, ENDLESS])
    out = tmp_path / "out.jsonl"
    assert main(["evaluate", f"input={src}", f"out={out}", "seeds=[42,43]"]) == 1
    rows = _lines(out)
    assert [r.get("line") for r in rows] == [1, 2, 3]
    assert "limits.max_cells" in rows[0]["error"]
    assert "limits.max_growth_steps" in rows[2]["error"]
    assert "error" not in rows[1] and len(rows[1]["rewards"]) == 2


def test_the_limits_are_configurable(tmp_path):
    long = random_genome(7, size_x=3, size_y=3, max_growth_steps=12_000)
    src = _write(tmp_path / "in.jsonl", [GOOD, long])
    out = tmp_path / "out.jsonl"
    assert main(["develop", f"input={src}", f"out={out}", "limits.max_cells=99"]) == 1
    first, second = _lines(out)
    assert "limits.max_cells = 99" in first["error"] and "max_growth_steps" in second["error"]
    args = ["limits.max_growth_steps=12000"]
    assert main(["develop", f"input={src}", f"out={out}", *args]) == 0
    first, second = _lines(out)
    assert first == grow_network(GOOD, 4, 2, dominant=True).to_record()
    limits = DevelopmentLimits(max_growth_steps=12_000)
    ref = develop_reference(long)
    assert second["neuron_ids"] == ref.neuron_ids.tolist()
    assert (develop(long, limits).weight == ref.weight).all()


@pytest.mark.parametrize(
    ("override", "message"),
    [("limits.max_cells=0", "limits.max_cells must be a positive integer"),
     ("limits.max_growth_steps=-3", "limits.max_growth_steps must be a positive integer")],
)  # fmt: skip
def test_bad_limits_fail_before_work(tmp_path, capsys, override, message):
    src = _write(tmp_path / "in.jsonl", [GOOD])
    out = tmp_path / "out.jsonl"
    for command in ("develop", "evaluate"):
        assert main([command, f"input={src}", f"out={out}", override]) == 2
        assert message in capsys.readouterr().err
        assert not out.exists()


def test_out_of_memory_is_an_error_line_too(tmp_path, monkeypatch):
    real = develop_module.develop_with_dominant

    def develop_or_fail(genome, input_dim, output_dim, limits):
        if genome.size_x == 31:
            raise MemoryError("Unable to allocate 7.3 TiB")
        return real(genome, input_dim, output_dim, limits)

    monkeypatch.setattr(develop_module, "develop_with_dominant", develop_or_fail)
    src = _write(tmp_path / "in.jsonl", [GOOD.replace(size_x=31), GOOD])
    out = tmp_path / "out.jsonl"
    assert main(["develop", f"input={src}", f"out={out}"]) == 1
    first, second = _lines(out)
    assert first["line"] == 1 and "out of memory developing this genome" in first["error"]
    assert "31 x 10 grid" in first["error"] and second["n_neurons"] >= 1


@pytest.mark.parametrize(
    ("override", "message"),
    [("size_x=600", "a 600 x 10 grid has 6000 cells"),
     ("growth_steps=20000", "'max_growth_steps': 20000 is over")],
)  # fmt: skip
def test_a_pool_over_the_limits_fails_before_work(tmp_path, capsys, override, message):
    out = tmp_path / "pool"
    args = ["pool", "n_seeds=10", "executor=serial", f"out={out}", override]
    assert main([*args, "limits.max_cells=5000"]) == 2
    assert message in capsys.readouterr().err
    assert not out.exists()


def test_a_pool_import_over_the_limits_fails_before_work(tmp_path, capsys):
    src = _write(tmp_path / "in.jsonl", [GOOD, HUGE_GRID])
    out = tmp_path / "pool"
    assert main(["pool", f"input={src}", "executor=serial", f"out={out}"]) == 2
    err = capsys.readouterr().err
    assert "line 2" in err and "limits.max_cells" in err
    assert not out.exists()


def test_the_library_develops_under_the_default_limits():
    with pytest.raises(DevelopmentLimitError, match="limits.max_cells"):
        develop(HUGE_GRID)
    with pytest.raises(DevelopmentLimitError, match="limits.max_growth_steps"):
        grow_network(ENDLESS, 4, 2)
    develop(HUGE_GRID.replace(size_x=10, size_y=10), limits=None)  # None: no limits


def test_the_command_defaults_are_the_library_defaults():
    for command in ("develop", "evaluate", "pool"):
        limits = compose(command, ["input=x", "out=y"] if command != "pool" else []).limits
        assert DevelopmentLimits(limits.max_cells, limits.max_growth_steps) == DEFAULT_LIMITS


def test_ga_genomes_stay_inside_the_default_limits():
    """Mutation moves a grid side by 1 and the step count by at most 20 per generation:
    even the largest preset campaign's genomes cannot reach the defaults."""
    for preset in ("cartpole", "acrobot", "acrobot_ns", "demo"):
        cfg = compose("campaign", [f"campaign={preset}"])
        gens = cfg.ga.generations + 1
        side = max(cfg.task.size_x, cfg.task.size_y) + gens
        assert side * side <= DEFAULT_LIMITS.max_cells
        assert cfg.task.growth_steps + 20 * gens <= DEFAULT_LIMITS.max_growth_steps


@pytest.mark.parametrize("seed", [1, 2, 3])
def test_a_huge_max_axon_length_costs_no_memory_and_grows_the_same_network(seed):
    """The axon table holds min(max_axon_length, cells, steps + 1) positions: an axon never
    revisits a cell and grows one cell per step."""
    g = random_genome(seed, size_x=5, size_y=4, max_growth_steps=60)
    g = g.replace(max_axon_length=10**9, axon_growth_threshold=0.0)  # axons grow freely
    assert GridState.start(g).axon.shape == (21, 20, 2)
    a, b = develop_reference(g), develop(g)
    assert (a.neuron_ids == b.neuron_ids).all() and (a.source == b.source).all()
    assert (a.target == b.target).all() and (a.weight == b.weight).all()
    short = g.replace(max_growth_steps=6, size_x=40, size_y=40)
    assert GridState.start(short).axon.shape[1] == 7
    a, b = develop_reference(short), develop(short)
    assert (a.source == b.source).all() and (a.weight == b.weight).all()


def test_genome_validation_is_unchanged_by_the_limits():
    """The limits bound development, not the genome domain: a big genome is a valid genome."""
    assert Genome.from_dict(HUGE_GRID.to_dict()) == HUGE_GRID
    assert Genome.from_dict(ENDLESS.to_dict()).max_growth_steps == 10**12


def test_show_names_a_genome_over_the_limits(tmp_path, capsys):
    src = _write(tmp_path / "in.jsonl", [HUGE_GRID])
    out = tmp_path / "fig.png"
    assert main(["show", f"input={src}", f"out={out}"]) == 2
    err = capsys.readouterr().err
    assert err.startswith("morphoplast show: line 1: genome fields 'size_x' x 'size_y'")
    assert not out.exists()


def test_a_ga_individual_over_the_limits_scores_zero():
    from morphoplast.evo.fitness import FitnessTask, individual_fitness

    task = FitnessTask("cartpole")
    result = individual_fitness(task, {"genome": HUGE_GRID.to_dict(), "eta": 0.0, "decay": 0.0})
    assert result == {
        "fitness": 0.0, "mean_reward": None, "n_neurons": 0, "n_edges": 0, "evaluated": False
    }  # fmt: skip
    good = individual_fitness(task, {"genome": GOOD.to_dict(), "eta": 0.0, "decay": 0.0})
    assert good["n_neurons"] > 0
