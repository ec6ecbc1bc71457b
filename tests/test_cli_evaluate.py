"""``morphoplast evaluate`` and the oracle on other gymnasium tasks."""

import json

import numpy as np
import pytest
from golden import load_golden
from morphoplast.development import Genome, grow_network, random_genome
from morphoplast.envs.physics import make_env
from morphoplast.evaluation.evaluator import Points
from morphoplast.evaluation.oracle import evaluate_on_env, task_dims
from morphoplast.evaluation.rollout import LENGTH, TOTAL
from morphoplast.runs.cli import main


def test_a_ga_population_file_evaluates_in_one_call(tmp_path):
    """Each line's own eta, decay, seeds and switch replace the command's grid."""
    records = [r for r in load_golden("ga_individuals") if r["task"] == "acrobot_ns"][:3]
    records += [next(r for r in load_golden("ga_individuals") if r["task"] == "acrobot")]
    src = tmp_path / "population.jsonl"
    src.write_text("".join(json.dumps(r) + "\n" for r in records))
    out = tmp_path / "out.jsonl"
    assert main(["evaluate", f"input={src}", f"out={out}", "task=acrobot", "eta=[0.5]"]) == 0
    rows = [json.loads(x) for x in out.read_text().splitlines()]
    assert [r["input"] for r in rows] == [0, 1, 2, 3]
    for row, rec in zip(rows, records, strict=True):
        assert row["eta"] == rec["eta"] and row["decay"] == rec["decay"]
        assert row["fitness"] == pytest.approx(rec["ref_fitness"], abs=1e-9)
        assert len(row["rewards"]) == 20


def test_rewards_only_rows_have_the_same_episodes_and_no_weight_changes(tmp_path):
    """weight_changes=false: every reward, length and fitness as with the |dw| sums (the
    kernels then compute only the neurons that reach an output); the |dw| fields null."""
    records = [r for r in load_golden("ga_individuals") if r["task"] == "acrobot"][:2]
    records += [load_golden("acrobot_networks")[-1]]
    src = tmp_path / "in.jsonl"
    src.write_text("".join(json.dumps(r) + "\n" for r in records))
    outs = {}
    for flag in ("true", "false"):
        outs[flag] = tmp_path / f"{flag}.jsonl"
        args = [f"input={src}", f"out={outs[flag]}", "task=acrobot", "eta=[-0.05,0.1]"]
        assert main(["evaluate", *args, f"weight_changes={flag}"]) == 0
    full, lean = ([json.loads(x) for x in outs[f].read_text().splitlines()] for f in outs)
    assert len(full) == len(lean) == 4  # 2 GA lines (their own point) + 2 grid points
    dw = ("mean_abs_dw", "phase1_mean_abs_dw", "phase2_mean_abs_dw")
    for a, b in zip(full, lean, strict=True):
        assert {k: v for k, v in a.items() if k not in dw} == {
            k: v for k, v in b.items() if k not in dw
        }
        assert all(b[k] == [None] * len(b["rewards"]) for k in dw)
        assert any(v > 0 for v in a["mean_abs_dw"]) or a["eta"] == 0.0


def test_grid_product_and_row_fields(tmp_path):
    rec = load_golden("cartpole_networks")[0]
    src = tmp_path / "g.json"
    src.write_text(json.dumps(rec["genome"]))
    out = tmp_path / "out.jsonl"
    args = [
        "evaluate",
        f"input={src}",
        f"out={out}",
        "eta=[-0.01,0.0,0.01]",
        "decay=[0.0,0.01]",
        "seeds=[1,2,3]",
        "variant=heavy_pole",
        "switch_step=50",
        "protocol=off_on",
    ]
    assert main(args) == 0
    rows = [json.loads(x) for x in out.read_text().splitlines()]
    assert [(r["eta"], r["decay"]) for r in rows] == [
        (e, d) for e in (-0.01, 0.0, 0.01) for d in (0.0, 0.01)
    ]
    for r in rows:
        assert len(r["rewards"]) == 3
        assert np.allclose(np.array(r["phase1_rewards"]) + r["phase2_rewards"], r["rewards"])
        assert all(p <= 49 for p in r["phase1_rewards"])  # switch before step 50
        assert r["phase1_mean_abs_dw"] == [0.0, 0.0, 0.0]  # OFF->ON: no change in phase 1


def test_default_is_the_frozen_network_on_seeds_42_to_61(tmp_path):
    rec = next(r for r in load_golden("cartpole_plastic"))
    src = tmp_path / "g.json"
    src.write_text(json.dumps({"genome": rec["genome"]}))
    out = tmp_path / "out.jsonl"
    assert main(["evaluate", f"input={src}", f"out={out}"]) == 0
    (row,) = [json.loads(x) for x in out.read_text().splitlines()]
    frozen = next(p for p in rec["points"] if p["eta"] == 0.0)
    assert row["rewards"] == frozen["rewards"]


def test_bad_lines_become_error_lines(tmp_path):
    rec = load_golden("cartpole_networks")[0]
    src = tmp_path / "in.jsonl"
    src.write_text(json.dumps(rec) + "\n[]\n" + json.dumps(rec | {"seeds": [-1]}) + "\n")
    out = tmp_path / "out.jsonl"
    assert main(["evaluate", f"input={src}", f"out={out}"]) == 1
    rows = [json.loads(x) for x in out.read_text().splitlines()]
    assert rows[0]["input"] == 0 and "error" not in rows[0]
    assert rows[1] == {"line": 2, "error": "expected a JSON object, got list"}
    assert rows[2]["line"] == 3 and "seeds" in rows[2]["error"]


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["variant=moon"], "unknown variant 'moon'"),
        (["protocol=sometimes"], "unknown protocol"),
        (["eta=[]"], "at least one eta"),
        (["weight_changes=maybe"], "weight_changes must be true or false, got 'maybe'"),
        (["backend=fastest"], "unknown backend 'fastest'"),
    ],
)
def test_bad_settings_fail_before_work(tmp_path, args, message, capsys):
    out = tmp_path / "out.jsonl"
    assert main(["evaluate", f"input={tmp_path / 'x'}", f"out={out}", *args]) == 2
    assert message in capsys.readouterr().err
    assert not out.exists()


@pytest.mark.parametrize("gym_id", ["MountainCar-v0", "FrozenLake-v1"])
def test_the_oracle_runs_other_gymnasium_tasks(gym_id):
    env = make_env(gym_id)
    obs_dim, n_actions = task_dims(env)
    genome = next(
        g
        for g in (random_genome(s, 10, 10) for s in range(100, 200))
        if grow_network(g, obs_dim, n_actions).n_neurons >= 10
    )
    net = grow_network(genome, obs_dim, n_actions)
    stats = evaluate_on_env(net, env, Points.grid([0.0, -0.01], [0.01]), seeds=[0, 1])
    assert stats.shape[:2] == (2, 2)
    assert (stats[..., LENGTH] >= 1).all()
    if gym_id == "MountainCar-v0":  # -1 per step, 200-step limit
        assert (stats[..., TOTAL] == -stats[..., LENGTH]).all()
    again = evaluate_on_env(net, env, Points.grid([0.0, -0.01], [0.01]), seeds=[0, 1])
    assert (again == stats).all()


def test_the_oracle_checks_the_network_fits_the_task():
    env = make_env("MountainCar-v0")
    net = grow_network(Genome.from_dict(load_golden("cartpole_networks")[0]["genome"]), 4, 2)
    with pytest.raises(ValueError, match="the task needs 2 / 3"):
        evaluate_on_env(net, env, Points.one(), seeds=[0])
