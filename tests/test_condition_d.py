"""Condition D (EXTENSIONS.md E2): the rule's named parameters co-evolve as genes after eta
and lambda; the campaign logs them to MLflow and compare reports them as it reports eta."""

from __future__ import annotations

import json
from functools import partial

import numpy as np
import pytest
from mlflow.tracking import MlflowClient
from morphoplast.evo.algorithm import GASettings, run_ga
from morphoplast.evo.conditions import make_condition
from morphoplast.evo.fitness import FitnessTask, individual_fitness
from morphoplast.evo.toolbox import GenomeShape, make_individual, make_toolbox
from morphoplast.runs.cli import main

ABCD_GENES = {
    "A": {"range": [-1.0, 1.0], "sigma": 0.1},
    "B": {"range": [-0.5, 0.5], "sigma": 0.05},
}


def condition_d(**overrides):
    return make_condition("D", "cartpole", genes=ABCD_GENES, **overrides)


def test_rule_genes_are_drawn_after_the_genome_eta_and_lambda():
    c_ind = make_toolbox(make_condition("C", "cartpole"), GenomeShape(10, 10)).individual(
        np.random.default_rng(7)
    )
    rng = np.random.default_rng(7)
    d_ind = make_toolbox(condition_d(), GenomeShape(10, 10)).individual(rng)
    assert d_ind.genome == c_ind.genome
    assert (d_ind.eta, d_ind.decay) == (c_ind.eta, c_ind.decay)
    assert list(d_ind.params) == ["A", "B"]
    assert -1.0 <= d_ind.params["A"] <= 1.0 and -0.5 <= d_ind.params["B"] <= 0.5
    # the next draws of the same generator are the genes' uniforms, A then B
    replay = np.random.default_rng(7)
    make_toolbox(make_condition("C", "cartpole"), GenomeShape(10, 10)).individual(replay)
    assert d_ind.params == {"A": replay.uniform(-1, 1), "B": replay.uniform(-0.5, 0.5)}


def test_crossover_and_mutation_of_rule_genes():
    condition = condition_d(gene_mutation_rate=1.0)
    toolbox = make_toolbox(condition, GenomeShape(10, 10))
    rng = np.random.default_rng(0)
    a, b = toolbox.individual(rng), toolbox.individual(rng)
    for seed in range(20):
        child = toolbox.mate(a, b, np.random.default_rng(seed))
        assert all(child.params[k] in (a.params[k], b.params[k]) for k in ("A", "B"))
    moved = toolbox.mutate(a, np.random.default_rng(1))
    assert all(moved.params[k] != a.params[k] for k in ("A", "B"))
    edge = make_individual(a.genome, a.eta, a.decay, {"A": 1.0, "B": -0.5})
    for seed in range(30):  # clipped into the ranges
        m = toolbox.mutate(edge, np.random.default_rng(seed))
        assert -1.0 <= m.params["A"] <= 1.0 and -0.5 <= m.params["B"] <= 0.5
    frozen = make_toolbox(condition_d(gene_mutation_rate=0.0), GenomeShape(10, 10))
    assert frozen.mutate(a, np.random.default_rng(1)).params == a.params


def test_rule_genes_are_in_the_cache_key_and_the_checkpoint_dict():
    toolbox = make_toolbox(condition_d(), GenomeShape(10, 10))
    a = toolbox.individual(np.random.default_rng(3))
    b = make_individual(a.genome, a.eta, a.decay, {"A": a.params["A"] + 0.25, "B": 0.0})
    assert a.cache_key() != b.cache_key() and a.key() != b.key()
    plain = make_individual(a.genome, a.eta, a.decay)
    assert plain.cache_key() == a.cache_key().split(":A=")[0]  # A/B/C keys unchanged
    assert "params" not in plain.to_dict()
    assert a.to_dict()["params"] == a.params


def test_fitness_runs_the_individuals_rule_parameters():
    """abcd with A = 1, B = C = D = 0 is the published rule bit for bit, so a D individual
    at those genes scores what a C individual scores under hebbian_decay."""
    toolbox = make_toolbox(make_condition("C", "cartpole"), GenomeShape(10, 10))
    rng = np.random.default_rng(11)
    population = [toolbox.individual(rng) for _ in range(12)]
    abcd, published = FitnessTask("cartpole", rule="abcd"), FitnessTask("cartpole")
    differs = 0
    for ind in population:
        data = ind.to_dict()
        base = individual_fitness(published, data)
        at_one = individual_fitness(abcd, data | {"params": {"A": 1.0, "B": 0.0}})
        assert at_one == base
        other = individual_fitness(abcd, data | {"params": {"A": -0.7, "B": 0.3}})
        differs += other["fitness"] != base["fitness"]
    assert differs > 0


def test_resume_of_a_condition_d_run_equals_the_uninterrupted_run(tmp_path):
    toolbox = make_toolbox(condition_d(), GenomeShape(10, 10))
    settings = GASettings(population=8, generations=3)
    evaluate_many = partial(map, partial(individual_fitness, FitnessTask("cartpole", rule="abcd")))

    def history(path):
        return [{k: v for k, v in h.items() if k != "eval_seconds"} for h in path]

    full = run_ga(toolbox, settings, 5, lambda jobs: list(evaluate_many(jobs)), tmp_path / "a")

    class Killed(Exception):
        pass

    def kill_after_one(stats, population):
        if stats["generation"] == 1:
            raise Killed

    ckpt = tmp_path / "b"
    with pytest.raises(Killed):
        run_ga(toolbox, settings, 5, lambda j: list(evaluate_many(j)), ckpt, kill_after_one)
    assert json.loads(ckpt.read_text())["generation"] == 1
    resumed = run_ga(toolbox, settings, 5, lambda j: list(evaluate_many(j)), ckpt)
    assert history(resumed.history) == history(full.history)
    assert [i.params for i in resumed.population] == [i.params for i in full.population]
    last = full.history[-1]
    assert {"best_rule.A", "mean_rule.A", "std_rule.A", "best_rule.B"} <= set(last)
    best = full.population[int(np.argmax([i.fitness.values[0] for i in full.population]))]
    assert last["best_rule.A"] == best.params["A"]


@pytest.fixture(scope="module")
def d_campaign(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("campaign_d")
    args = [
        "campaign",
        "campaign=cartpole_abcd",
        "seeds=[1,2,3]",
        "ga.population=8",
        "ga.generations=2",
        "executor=serial",
        "progress=false",
        f"out={tmp / 'out'}",
        f"tracking_uri=sqlite:///{tmp / 'mlflow.db'}",
        f"artifact_root={tmp / 'artifacts'}",
    ]
    assert main(args) == 0
    return tmp


def test_condition_d_campaign_into_mlflow_with_compare(d_campaign):
    uri = f"sqlite:///{d_campaign / 'mlflow.db'}"
    client = MlflowClient(tracking_uri=uri)
    exp = client.get_experiment_by_name("cartpole_abcd")
    runs = client.search_runs([exp.experiment_id])
    d_runs = [r for r in runs if r.data.tags.get("condition") == "D"]
    assert len(d_runs) == 3
    for run in d_runs:
        history = client.get_metric_history(run.info.run_id, "best_rule.C")
        assert sorted(m.step for m in history) == [0, 1, 2]
        assert all(-1.0 <= m.value <= 1.0 for m in history)
        assert run.data.params["rule"] == "abcd"
    c_run = next(r for r in runs if r.data.tags.get("condition") == "C")
    assert not any(m.startswith("best_rule.") for m in c_run.data.metrics)

    compare = next(r for r in runs if r.data.tags.get("report") == "compare")
    for name in "ABCD":
        assert f"rule.{name}.sign_test_p.D" in compare.data.metrics
    assert "eta_sign_test_p.D" in compare.data.metrics and "eta_sign_test_p" in compare.data.metrics
    report = (d_campaign / "out" / "compare" / "report.md").read_text()
    assert "## Co-evolved rule parameters" in report
    assert "## Evolved eta (condition D" in report
    genes = (d_campaign / "out" / "compare" / "rule_genes.csv").read_text().splitlines()
    assert genes[0].startswith("condition,parameter,runs,negative,positive,sign_test_p")
    assert len(genes) == 1 + 4
    # the report's final values are the checkpoints' best individuals
    for run in d_runs:
        ckpt = d_campaign / "out" / "D" / run.data.tags["seed"] / "checkpoint.json"
        last = json.loads(ckpt.read_text())["history"][-1]
        assert run.data.metrics["best_rule.A"] == last["best_rule.A"]


@pytest.mark.parametrize(
    "override, message",
    [
        ("conditions=[D]", "set plasticity.D.genes"),
        ("+plasticity.D.genes.Q={range:[0,1],sigma:0.1}", "no parameter 'Q'"),
        ("plasticity.D.genes.A.range=[1,-1]", "finite low < high"),
        ("encoding=neat", "runs with encoding=morphonas"),
    ],
)
def test_bad_condition_d_config_fails_before_anything_runs(tmp_path, override, message, capsys):
    preset = "campaign=demo" if override == "conditions=[D]" else "campaign=cartpole_abcd"
    args = ["campaign", preset, override, f"out={tmp_path / 'out'}", "progress=false"]
    args += [f"tracking_uri=sqlite:///{tmp_path / 'mlflow.db'}"]
    assert main(args) != 0
    assert message in capsys.readouterr().err
    assert not (tmp_path / "out").exists() and not (tmp_path / "mlflow.db").exists()


def test_rule_gene_ranges_are_checked_against_the_rule(tmp_path, capsys):
    args = [
        "campaign",
        "campaign=demo",
        "conditions=[D]",
        "task.rule=modulated",
        "plasticity.D.genes={tau:{range:[0.5,20],sigma:1}}",
        f"out={tmp_path / 'out'}",
        f"tracking_uri=sqlite:///{tmp_path / 'mlflow.db'}",
    ]
    assert main(args) != 0
    assert "tau must be >= 1" in capsys.readouterr().err


def test_a_rule_gene_outside_condition_d_is_refused():
    with pytest.raises(ValueError, match="only condition D"):
        make_condition("C", "cartpole", genes=ABCD_GENES)
