"""Bad settings stop a command before any work with the message alone: a campaign's
initial genome settings and condition ranges, evaluate's and sweeps' decay values."""

import pytest
from morphoplast.runs.cli import main


def campaign(tmp_path, *overrides):
    return [
        "campaign", "campaign=demo", "seeds=[1000]", "executor=serial", "progress=false",
        f"out={tmp_path / 'out'}", f"tracking_uri=sqlite:///{tmp_path / 'mlflow.db'}",
        f"artifact_root={tmp_path / 'artifacts'}", *overrides,
    ]  # fmt: skip


def assert_refused(capsys, tmp_path, message, command="campaign"):
    err = capsys.readouterr().err
    assert err.startswith(f"morphoplast {command}: "), err
    assert message in err
    assert len(err.strip().splitlines()) == 1, err
    assert not (tmp_path / "out").exists() and not (tmp_path / "mlflow.db").exists()


@pytest.mark.parametrize(
    ("override", "message"),
    [
        ("task.size_x=0", "task.size_x: genome field 'size_x': 0 must be a positive integer"),
        ("task.size_y=-4", "task.size_y: genome field 'size_y': -4 must be a positive integer"),
        ("task.size_x=2.5", "task.size_x: genome field 'size_x': 2.5 is not an integer"),
        ("task.growth_steps=0", "task.growth_steps: genome field 'max_growth_steps': 0 must be"),
        ("task.growth_steps=abc", "task.growth_steps: genome field 'max_growth_steps': 'abc'"),
        ("task.morphogens=2", "task.morphogens: genome field 'num_morphogens': 2 must be >= 3"),
        ("task.size_x=1000 task.size_y=1000", "a 1000 x 1000 grid has 1000000 cells, over"),
        ("task.growth_steps=20000", "'max_growth_steps': 20000 is over the development limit"),
    ],
)
def test_invalid_genome_settings_fail_before_work(tmp_path, capsys, override, message):
    assert main(campaign(tmp_path, *override.split())) == 2
    assert_refused(capsys, tmp_path, message)


@pytest.mark.parametrize(
    ("override", "message"),
    [
        ("plasticity.C.decay_range=[-0.1,0.1]", "plasticity.C: decay (lambda) and decay_range"),
        ("plasticity.C.decay_range=[0.0,1.5]", "decay_range [0.0, 1.5]"),
        ("plasticity.B.decay=-0.01", "plasticity.B: decay (lambda) and decay_range must lie"),
    ],
)
def test_condition_decay_outside_the_rule_domain_fails_before_work(
    tmp_path, capsys, override, message
):
    assert main(campaign(tmp_path, override)) == 2
    assert_refused(capsys, tmp_path, message)


def _genome_file(tmp_path):
    import json

    from morphoplast.development import random_genome

    genome = random_genome(3_000_005).to_dict()
    lines = [{"genome": genome}, {"genome": genome, "decay": [-0.5]}, {"genome": genome}]
    src = tmp_path / "in.jsonl"
    src.write_text("".join(json.dumps(line) + "\n" for line in lines))
    return src


@pytest.mark.parametrize("decay", ["[-0.5]", "[0.0,1.5]", "-0.001"])
def test_evaluate_refuses_a_decay_outside_the_rule_domain(tmp_path, capsys, decay):
    out = tmp_path / "out.jsonl"
    args = ["evaluate", f"input={_genome_file(tmp_path)}", f"out={out}", f"decay={decay}"]
    assert main(args) == 2
    err = capsys.readouterr().err
    assert "decay (lambda) values must lie in [0, 1], the rule's domain" in err
    assert len(err.strip().splitlines()) == 1 and not out.exists()


def test_a_line_with_a_negative_decay_is_an_error_line(tmp_path):
    import json

    out = tmp_path / "out.jsonl"
    args = ["evaluate", f"input={_genome_file(tmp_path)}", f"out={out}", "seeds=[42]"]
    assert main(args) == 1
    rows = [json.loads(line) for line in out.read_text().splitlines()]
    assert [r["line"] for r in rows] == [1, 2, 3]
    assert "the line's decay (lambda) values must lie in [0, 1]" in rows[1]["error"]
    assert "error" not in rows[0] and "error" not in rows[2]


@pytest.mark.parametrize("decay", ["[-0.5]", "[0.0,-0.01]", "[2.0]"])
def test_a_sweep_refuses_a_decay_outside_the_rule_domain(tmp_path, capsys, decay):
    out = tmp_path / "sweep"
    args = ["sweep", "study=primary", f"grid.decay={decay}", f"pool={tmp_path / 'pool'}"]
    assert main([*args, f"out={out}", "executor=serial"]) == 2
    err = capsys.readouterr().err
    assert "grid.decay values must lie in [0, 1]" in err
    assert len(err.strip().splitlines()) == 1 and not out.exists()


def test_a_condition_override_in_range_is_applied():
    from morphoplast.runs.campaign import campaign_specs
    from morphoplast.runs.cli import compose

    specs = campaign_specs(compose("campaign", ["plasticity.C.decay_range=[0.0,0.05]"]))
    (c,) = {s.condition for s in specs if s.condition.name == "C"}
    assert c.decay_range == (0.0, 0.05) and c.eta_range == (-0.5, 0.5)
    (b,) = {s.condition for s in specs if s.condition.name == "B"}
    assert (b.eta, b.decay) == (-0.01, 0.01)  # null: the paper's values
