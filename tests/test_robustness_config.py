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
