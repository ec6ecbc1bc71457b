"""Campaigns of every encoding into MLflow, kill-and-resume, executors, compare, bad input."""

import json
from pathlib import Path

import pytest
from mlflow.tracking import MlflowClient
from morphoplast.runs import campaign as campaign_module
from morphoplast.runs.cli import main

TINY = [
    "seeds=[1000]",
    "conditions=[A,C]",
    "ga.population=10",
    "ga.generations=2",
    "task.episode_seeds=[42,43,44]",
    "executor=serial",
    "progress=false",
    "compare=false",
]


def args(tmp: Path, preset: str, *extra: str) -> list[str]:
    return [
        "campaign",
        f"campaign={preset}",
        *TINY,
        f"out={tmp / preset}",
        f"tracking_uri=sqlite:///{tmp / 'mlflow.db'}",
        f"artifact_root={tmp / 'artifacts'}",
        *extra,
    ]


def runs_of(tmp: Path, experiment: str) -> dict:
    client = MlflowClient(tracking_uri=f"sqlite:///{tmp / 'mlflow.db'}")
    exp = client.get_experiment_by_name(experiment)
    runs = client.search_runs([exp.experiment_id], filter_string="tags.condition != ''")
    return {r.data.tags["morphoplast.key"]: r for r in runs}


def final_state(out: Path) -> dict:
    state = {}
    for ckpt in sorted(out.glob("*/*/checkpoint.json")):
        data = json.loads(ckpt.read_text())
        for h in data["history"]:
            h.pop("eval_seconds")
        data.pop("history")
        state[str(ckpt.parent.relative_to(out))] = data
    return state


# the paper's tasks x the three encodings; HyperNEAT's Acrobot grid made small here
PRESETS = [
    ("cartpole_neat", []),
    ("cartpole_hyperneat", []),
    ("cartpole_direct", []),
    ("acrobot_neat", []),
    ("acrobot_hyperneat", ["task.size_x=6", "task.size_y=6"]),
    ("acrobot_direct", []),
]


@pytest.fixture(scope="module")
def campaigns(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("encodings")
    for preset, extra in PRESETS:
        assert main(args(tmp, preset, *extra)) == 0, preset
    return tmp


@pytest.mark.parametrize("preset", [p for p, _ in PRESETS])
def test_campaign_of_each_encoding_into_mlflow(campaigns, preset):
    runs = runs_of(campaigns, preset)
    assert sorted(runs) == [f"{preset}/A/1000", f"{preset}/C/1000"]
    encoding = preset.split("_")[1]
    client = MlflowClient(tracking_uri=f"sqlite:///{campaigns / 'mlflow.db'}")
    for run in runs.values():
        assert run.data.tags["encoding"] == encoding
        assert run.data.params["encoding"] == encoding
        assert run.data.tags["morphoplast.done"] == "true"
        steps = [m.step for m in client.get_metric_history(run.info.run_id, "best_fitness")]
        assert sorted(steps) == [0, 1, 2]
        artifacts = {a.path for a in client.list_artifacts(run.info.run_id)}
        assert {"best_genome.json", "generations.csv", "final_population.json"} <= artifacts
    best = json.loads((campaigns / preset / "C" / "1000" / "artifacts" / "best_genome.json")
                      .read_text())  # fmt: skip
    assert best["encoding"] == encoding and 0.0 <= best["fitness"] <= 1.0
    a = json.loads((campaigns / preset / "A" / "1000" / "artifacts" / "best_genome.json")
                   .read_text())  # fmt: skip
    assert a["eta"] == 0.0 and a["decay"] == 0.0


def test_compare_across_encodings(campaigns, tmp_path):
    uri = f"sqlite:///{campaigns / 'mlflow.db'}"
    experiments = "experiments=[cartpole_neat,cartpole_hyperneat,cartpole_direct]"
    rc = main(
        ["compare_encodings", experiments, f"tracking_uri={uri}", f"out={tmp_path}", "level=0.2"]
    )
    assert rc == 0
    text = (tmp_path / "report.md").read_text()
    assert "Mann-Whitney" in text and "evaluations to level" in text
    import pandas as pd

    summary = pd.read_csv(tmp_path / "summary.csv")
    assert set(summary.encoding) == {"neat", "hyperneat", "direct"}
    assert set(summary.condition) == {"A", "C"}
    tests = pd.read_csv(tmp_path / "tests.csv")
    assert len(tests[(tests.metric == "best_fitness")]) == 2 * 3  # 3 pairs x 2 conditions


NEAT_RUN = ["conditions=[C]", "ga.generations=4", "neat.node_add_prob=0.6"]


def test_neat_kill_and_resume_equals_uninterrupted(tmp_path, monkeypatch):
    whole = tmp_path / "whole"
    assert main(args(whole, "cartpole_neat", *NEAT_RUN)) == 0
    killed = tmp_path / "killed"
    original = campaign_module.CampaignProgress.generation

    def kill_at_2(self, stats):
        original(self, stats)
        if stats["generation"] == 2:
            raise KeyboardInterrupt

    monkeypatch.setattr(campaign_module.CampaignProgress, "generation", kill_at_2)
    assert main(args(killed, "cartpole_neat", *NEAT_RUN)) == 130
    monkeypatch.setattr(campaign_module.CampaignProgress, "generation", original)
    ckpt = json.loads((killed / "cartpole_neat" / "C" / "1000" / "checkpoint.json").read_text())
    assert ckpt["generation"] == 2
    assert main(args(killed, "cartpole_neat", *NEAT_RUN)) == 0
    a, b = final_state(whole / "cartpole_neat"), final_state(killed / "cartpole_neat")
    assert a == b and a["C/1000"]["generation"] == 4
    ra, rb = runs_of(whole, "cartpole_neat"), runs_of(killed, "cartpole_neat")
    ca = MlflowClient(tracking_uri=f"sqlite:///{whole / 'mlflow.db'}")
    cb = MlflowClient(tracking_uri=f"sqlite:///{killed / 'mlflow.db'}")
    key = "cartpole_neat/C/1000"
    ha = sorted(
        (m.step, m.value) for m in ca.get_metric_history(ra[key].info.run_id, "best_fitness")
    )
    hb = sorted(
        (m.step, m.value) for m in cb.get_metric_history(rb[key].info.run_id, "best_fitness")
    )
    assert ha == hb and len(ha) == 5


@pytest.mark.parametrize("kind", ["processes", "dask"])
def test_neat_results_do_not_depend_on_the_executor(tmp_path, kind):
    serial = tmp_path / "serial"
    other = tmp_path / kind
    run = ["conditions=[C]", "ga.generations=1"]
    assert main(args(serial, "cartpole_hyperneat", *run)) == 0
    assert main(args(other, "cartpole_hyperneat", *run, f"executor={kind}",
                     "executor.workers=2")) == 0  # fmt: skip
    assert final_state(serial / "cartpole_hyperneat") == final_state(other / "cartpole_hyperneat")


def test_bad_input(tmp_path, capsys):
    assert main(args(tmp_path, "cartpole", "encoding=hyperneet")) == 2
    err = capsys.readouterr().err
    assert "unknown encoding 'hyperneet'" in err and "morphonas, neat, hyperneat, direct" in err
    bad = tmp_path / "bad.ini"
    from morphoplast.evo.encodings.neat_ga import NeatSettings, config_text

    bad.write_text(config_text(NeatSettings(), "neat", 4, 2, 10).replace(
        "conn_add_prob = 0.5", "conn_add_prob = often"))  # fmt: skip
    assert main(args(tmp_path, "cartpole_neat", f"neat.config={bad}")) == 2
    assert "conn_add_prob" in capsys.readouterr().err
    assert main(args(tmp_path, "cartpole_neat", "+neat.bogus=1")) == 2
    assert "bogus" in capsys.readouterr().err
    assert main(args(tmp_path, "cartpole_direct", "direct.neurons=1")) == 2
    assert "direct.neurons" in capsys.readouterr().err
