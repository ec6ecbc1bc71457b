"""``morphoplast evaluate rule=... params.X=[...]`` and its bad input."""

import json

import pytest
from golden import load_golden
from morphoplast.runs.cli import main


@pytest.fixture
def genome_file(tmp_path):
    rec = load_golden("cartpole_networks")[0]
    src = tmp_path / "g.json"
    src.write_text(json.dumps(rec["genome"]))
    return src


def _rows(out):
    return [json.loads(x) for x in out.read_text().splitlines()]


def test_evaluate_an_abcd_grid(tmp_path, genome_file):
    out = tmp_path / "out.jsonl"
    args = ["evaluate", f"input={genome_file}", f"out={out}", "seeds=[42,43]",
            "eta=[0.0,0.05]", "decay=[0.01]", "rule=abcd", "params.A=[1.0,0.5]",
            "params.B=[0.0,0.1]"]  # fmt: skip
    assert main(args) == 0
    rows = _rows(out)
    assert [(r["eta"], r["A"], r["B"]) for r in rows] == [
        (e, a, b) for e in (0.0, 0.05) for a in (1.0, 0.5) for b in (0.0, 0.1)
    ]
    # A=1, B=0 is the published rule: the same row as rule=hebbian_decay
    pub = tmp_path / "pub.jsonl"
    assert main(["evaluate", f"input={genome_file}", f"out={pub}", "seeds=[42,43]",
                 "eta=[0.05]", "decay=[0.01]"]) == 0  # fmt: skip
    want = _rows(pub)[0]
    got = next(r for r in rows if r["eta"] == 0.05 and r["A"] == 1.0 and r["B"] == 0.0)
    assert got["rewards"] == want["rewards"]
    assert got["mean_abs_dw"] == want["mean_abs_dw"]


@pytest.mark.parametrize(
    "extra, message",
    [
        (["rule=nope"], "known rules"),
        (["rule=abcd", "params.tau=[2.0]"], "no parameter 'tau'"),
        (["rule=abcd", "params.A=[nan]"], "finite"),
        (["rule=oja", "params.w_max=[-1.0]"], "w_max"),
    ],
)
def test_bad_rule_input_stops_before_work(tmp_path, genome_file, capsys, extra, message):
    out = tmp_path / "out.jsonl"
    code = main(["evaluate", f"input={genome_file}", f"out={out}", *extra])
    assert code != 0
    assert message in capsys.readouterr().err
    assert not out.exists()


def test_morphogen_signed_through_evaluate(tmp_path, genome_file):
    """Gains all 1 are the published rule; mixed signs change the run."""
    out = tmp_path / "out.jsonl"
    args = ["evaluate", f"input={genome_file}", f"out={out}", "seeds=[42,43,44]",
            "eta=[0.05]", "decay=[0.01]", "rule=morphogen_signed", "params.g0=[1.0,-1.0]",
            "params.g1=[1.0,0.5]"]  # fmt: skip
    assert main(args) == 0
    rows = _rows(out)
    pub = tmp_path / "pub.jsonl"
    assert main(["evaluate", f"input={genome_file}", f"out={pub}", "seeds=[42,43,44]",
                 "eta=[0.05]", "decay=[0.01]"]) == 0  # fmt: skip
    want = _rows(pub)[0]
    same = next(r for r in rows if r["g0"] == 1.0 and r["g1"] == 1.0)
    assert same["rewards"] == want["rewards"] and same["mean_abs_dw"] == want["mean_abs_dw"]
    mixed = next(r for r in rows if r["g0"] == -1.0 and r["g1"] == 0.5)
    assert mixed["mean_abs_dw"] != want["mean_abs_dw"]


def test_dominant_morphogen_ties_go_to_the_lowest_index():
    from types import SimpleNamespace

    import numpy as np
    from morphoplast.development.dominant import dominant_of_state

    m = np.zeros((3, 2, 2))
    m[:, 0, 0] = [0.1, 0.5, 0.5]  # tie 1/2 -> 1
    m[:, 1, 1] = [0.7, 0.2, 0.7]  # tie 0/2 -> 0
    m[:, 0, 1] = [0.0, 0.0, 0.3]
    state = SimpleNamespace(morphogens=m, position=np.array([[0, 0], [0, 0], [1, 1], [0, 1]]))
    assert dominant_of_state(state, np.array([1, 2, 3])).tolist() == [1, 0, 2]


def test_develop_with_dominant_is_the_developed_network():
    import numpy as np
    from morphoplast.development import grow_network
    from morphoplast.development.dominant import develop_with_dominant
    from morphoplast.runs.records import genome_of

    genome = genome_of(load_golden("cartpole_networks")[0]["genome"])
    a, b = grow_network(genome, 4, 2), develop_with_dominant(genome, 4, 2)
    assert np.array_equal(a.pre, b.pre) and np.array_equal(a.post, b.post)
    assert np.array_equal(a.weight, b.weight) and np.array_equal(a.inputs, b.inputs)
    assert b.dominant.shape == (a.n_neurons,) and b.dominant.max() < genome.num_morphogens


def test_develop_records_carry_the_dominant_morphogen(tmp_path):
    import numpy as np
    from morphoplast.development import Network, grow_network
    from morphoplast.runs.records import genome_of

    golden = load_golden("cartpole_networks")[:3]
    genomes = tmp_path / "genomes.jsonl"
    genomes.write_text("".join(json.dumps({"genome": g["genome"]}) + "\n" for g in golden))
    out = tmp_path / "nets.jsonl"
    assert main(["develop", f"input={genomes}", f"out={out}"]) == 0
    for line, g in zip(_rows(out), golden, strict=True):
        want = grow_network(genome_of(g["genome"]), 4, 2, dominant=True)
        assert line["dominant"] == want.dominant.tolist()
        assert line["edges"] == g["edges"]  # still the published network
        back = Network.from_record(line, 4, 2)
        assert np.array_equal(back.dominant, want.dominant)
    with pytest.raises(ValueError, match="one morphogen index >= 0 per neuron"):
        Network.from_record(line | {"dominant": [0, 1]}, 4, 2)


def test_a_campaign_runs_morphogen_signed_on_developed_networks():
    """The GA develops with the dominant morphogen when the rule reads it: at gains 1 the
    fitness is the published rule's; mixed gains change it."""
    from morphoplast.evo.fitness import FitnessTask, individual_fitness
    from morphoplast.runs.records import genome_of

    signed, published = FitnessTask("cartpole", rule="morphogen_signed"), FitnessTask("cartpole")
    differs = 0
    for record in load_golden("cartpole_networks")[:3]:
        ind = {"genome": genome_of(record["genome"]).to_dict(), "eta": 0.1, "decay": 0.01}
        got = individual_fitness(signed, ind)
        assert got == individual_fitness(published, ind)
        mixed = individual_fitness(signed, ind | {"params": {"g0": -1.0, "g2": 0.5}})
        differs += mixed["fitness"] != got["fitness"]
    assert differs > 0
