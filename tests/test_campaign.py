"""GA campaigns end to end: MLflow, compare, kill-and-resume, executors, bad configs."""

import json
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from mlflow.tracking import MlflowClient
from morphoplast.evo.algorithm import GASettings, run_ga
from morphoplast.evo.conditions import make_condition
from morphoplast.evo.executors import make_executor
from morphoplast.evo.fitness import FitnessTask, individual_fitness
from morphoplast.evo.toolbox import GenomeShape, make_toolbox
from morphoplast.runs.cli import main

SMALL = [
    "campaign=cartpole",
    "seeds=[1000,1001]",
    "ga.population=10",
    "ga.generations=3",
    "executor=serial",
    "progress=false",
]


def campaign_args(tmp: Path, *extra: str) -> list[str]:
    return [
        "campaign",
        *SMALL,
        f"out={tmp / 'out'}",
        f"tracking_uri=sqlite:///{tmp / 'mlflow.db'}",
        f"artifact_root={tmp / 'artifacts'}",
        *extra,
    ]


def cli(*args: str, **kwargs) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", "morphoplast.runs.cli", *args],
        capture_output=True,
        text=True,
        **kwargs,
    )


def campaign_runs(uri: str, experiment: str = "cartpole_10x10") -> dict:
    client = MlflowClient(tracking_uri=uri)
    exp = client.get_experiment_by_name(experiment)
    runs = client.search_runs([exp.experiment_id], filter_string="tags.condition != ''")
    return {r.data.tags["morphoplast.key"]: r for r in runs}


def metric_steps(uri: str, run_id: str, metric: str) -> list[tuple[int, float]]:
    history = MlflowClient(tracking_uri=uri).get_metric_history(run_id, metric)
    return sorted((m.step, m.value) for m in history)


def final_state(out: Path) -> dict:
    """Per run: the final population (genomes, plasticity, fitness) and the history
    without wall-clock timings."""
    state = {}
    for ckpt in sorted(out.glob("*/*/checkpoint.json")):
        data = json.loads(ckpt.read_text())
        history = [{k: v for k, v in h.items() if k != "eval_seconds"} for h in data["history"]]
        state[str(ckpt.parent.relative_to(out))] = (data["population"], history)
    return state


@pytest.fixture(scope="module")
def finished_campaign(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("campaign")
    assert main(campaign_args(tmp)) == 0
    return tmp


def test_small_campaign_end_to_end(finished_campaign):
    tmp = finished_campaign
    uri = f"sqlite:///{tmp / 'mlflow.db'}"
    runs = campaign_runs(uri)
    assert sorted(runs) == [f"cartpole_10x10/{c}/{s}" for c in "ABC" for s in (1000, 1001)]
    for key, run in runs.items():
        assert run.info.status == "FINISHED" and run.data.tags["morphoplast.done"] == "true"
        params = run.data.params
        assert params["condition"] == key.split("/")[1] and params["task"] == "cartpole"
        assert params["ga.population"] == "10" and params["ga.elites"] == "2"
        for metric in (
            "best_fitness",
            "mean_fitness",
            "median_fitness",
            "std_fitness",
            "viable",
            "best_eta",
            "best_decay",
            "mean_eta",
            "std_eta",
            "best_reward",
            "eval_seconds",
        ):
            assert [s for s, _ in metric_steps(uri, run.info.run_id, metric)] == [0, 1, 2, 3]
        artifacts = {a.path for a in MlflowClient(uri).list_artifacts(run.info.run_id)}
        assert artifacts >= {
            "best_genome.json",
            "final_population.json",
            "generations.csv",
            "convergence.png",
        }
    # Condition semantics: A frozen, B fixed at the CartPole defaults, C evolved in range.
    for seed in (1000, 1001):
        pop = json.loads((tmp / "out" / "A" / str(seed) / "checkpoint.json").read_text())
        assert {(i["eta"], i["decay"]) for i in pop["population"]} == {(0.0, 0.0)}
        pop = json.loads((tmp / "out" / "B" / str(seed) / "checkpoint.json").read_text())
        assert {(i["eta"], i["decay"]) for i in pop["population"]} == {(-0.01, 0.01)}
        pop = json.loads((tmp / "out" / "C" / str(seed) / "checkpoint.json").read_text())
        assert all(-0.5 <= i["eta"] <= 0.5 and 0.0 <= i["decay"] <= 0.1 for i in pop["population"])
        run_id = runs[f"cartpole_10x10/C/{seed}"].info.run_id
        assert metric_steps(uri, run_id, "std_eta")[0][1] > 0.1  # initial U(-0.5, 0.5) etas
    # elitism: best fitness never decreases
    for key, run in runs.items():
        best = [v for _, v in metric_steps(uri, run.info.run_id, "best_fitness")]
        assert all(b >= a for a, b in zip(best, best[1:], strict=False)), key


def test_compare_report(finished_campaign):
    tmp = finished_campaign
    uri = f"sqlite:///{tmp / 'mlflow.db'}"
    assert (
        main(
            [
                "compare",
                "experiment=cartpole_10x10",
                f"tracking_uri={uri}",
                f"out={tmp / 'report'}",
                "level=0.05",
            ]
        )
        == 0
    )
    report = (tmp / "report" / "report.md").read_text()
    assert "Mann-Whitney" in report and "binomial sign test" in report
    for figure in ("convergence.png", "eta_trajectories.png", "final_distributions.png"):
        assert (tmp / "report" / figure).stat().st_size > 10_000
    runs_csv = (tmp / "report" / "runs.csv").read_text().splitlines()
    assert len(runs_csv) == 1 + 6
    client = MlflowClient(uri)
    exp = client.get_experiment_by_name("cartpole_10x10")
    compare = client.search_runs([exp.experiment_id], "tags.report = 'compare'")
    assert compare and {a.path for a in client.list_artifacts(compare[0].info.run_id)} == {
        "compare"
    }


def test_rerun_of_a_finished_campaign_changes_nothing(finished_campaign):
    tmp = finished_campaign
    uri = f"sqlite:///{tmp / 'mlflow.db'}"
    before = final_state(tmp / "out")
    assert main(campaign_args(tmp, "compare=false")) == 0
    assert final_state(tmp / "out") == before
    for run in campaign_runs(uri).values():
        assert [s for s, _ in metric_steps(uri, run.info.run_id, "best_fitness")] == [0, 1, 2, 3]


# The campaign process kills itself with SIGKILL at a fixed moment of run B/1000's
# generation 2: a poll of the checkpoint from outside raced the GA (a 10-individual
# generation takes milliseconds), and the moments that matter are these two.
KILLED_AT = """
import os, signal, sys
from morphoplast.evo import algorithm
from morphoplast.runs.cli import main

moment, args = sys.argv[1], sys.argv[2:]
save = algorithm.save_checkpoint

def save_checkpoint(path, run_seed, settings, generation, *rest, **kwargs):
    victim = path.parent.parts[-2:] == ("B", "1000") and generation == 2
    if victim and moment == "evaluated":  # its work done, not yet on disk
        os.kill(os.getpid(), signal.SIGKILL)
    save(path, run_seed, settings, generation, *rest, **kwargs)
    if victim and moment == "checkpointed":  # on disk, not yet in MLflow
        os.kill(os.getpid(), signal.SIGKILL)

algorithm.save_checkpoint = save_checkpoint
sys.exit(main(args))
"""


@pytest.mark.parametrize("moment", ["evaluated", "checkpointed"])
def test_kill_and_resume_gives_the_uninterrupted_result(tmp_path, finished_campaign, moment):
    args = campaign_args(tmp_path, "compare=false")
    killed = subprocess.run(
        [sys.executable, "-c", KILLED_AT, moment, *args],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
        text=True,
        timeout=600,
    )
    assert killed.returncode == -signal.SIGKILL, killed.stderr
    victim = tmp_path / "out" / "B" / "1000" / "checkpoint.json"
    on_disk = json.loads(victim.read_text())["generation"]
    assert on_disk == {"evaluated": 1, "checkpointed": 2}[moment]
    uri, ref_uri = (f"sqlite:///{d / 'mlflow.db'}" for d in (tmp_path, finished_campaign))
    ref = campaign_runs(ref_uri)
    key = next(k for k, r in ref.items() if r.data.tags["condition"] == "B"
               and r.data.tags["seed"] == "1000")  # fmt: skip
    run_id = campaign_runs(uri)[key].info.run_id
    logged = [step for step, _ in metric_steps(uri, run_id, "best_fitness")]
    assert logged == [0, 1]  # generation 2 is not in MLflow yet
    assert main(args) == 0  # the same command again continues
    assert final_state(tmp_path / "out") == final_state(finished_campaign / "out")
    runs = campaign_runs(uri)
    assert sorted(runs) == sorted(ref)
    for key in runs:
        for metric in ("best_fitness", "mean_eta", "viable", "best_edges"):
            got = metric_steps(uri, runs[key].info.run_id, metric)
            assert got == metric_steps(ref_uri, ref[key].info.run_id, metric), (key, metric)


@pytest.fixture(scope="module")
def ga_setup():
    condition = make_condition("C", "cartpole")
    toolbox = make_toolbox(condition, GenomeShape(10, 10))
    task = FitnessTask("cartpole")
    return toolbox, task


@pytest.mark.parametrize("kind", ["processes", "dask"])
def test_same_result_serial_processes_and_dask(tmp_path, ga_setup, kind):
    toolbox, task = ga_setup
    settings = GASettings(population=10, generations=2)
    results = {}
    for name, executor in (
        ("serial", make_executor("serial")),
        (kind, make_executor(kind, workers=2)),
    ):
        try:
            evaluate_many = lambda items, ex=executor: ex.map(  # noqa: E731
                _fitness_of, [(task, i) for i in items]
            )
            result = run_ga(toolbox, settings, 1000, evaluate_many, tmp_path / name / "ck.json")
        finally:
            executor.close()
        results[name] = (
            [(i.to_dict(), i.fitness.values) for i in result.population],
            [{k: v for k, v in h.items() if k != "eval_seconds"} for h in result.history],
        )
    assert results["serial"] == results[kind]


def _fitness_of(job):
    task, individual = job
    return individual_fitness(task, individual)


def test_ga_is_a_function_of_its_seed(tmp_path, ga_setup):
    toolbox, task = ga_setup
    settings = GASettings(population=10, generations=1)
    serial = make_executor("serial")
    run = lambda seed, d: run_ga(  # noqa: E731
        toolbox,
        settings,
        seed,
        lambda items: serial.map(_fitness_of, [(task, i) for i in items]),
        tmp_path / d / "ck.json",
    )
    a, b, c = run(7, "a"), run(7, "b"), run(8, "c")
    keys = lambda r: [i.key() for i in r.population]  # noqa: E731
    assert keys(a) == keys(b) and keys(a) != keys(c)


@pytest.mark.parametrize(
    ("override", "message"),
    [
        ("task.name=walker", "unknown task 'walker'"),
        ("ga.population=-5", "ga.population must be >= 2"),
        ("ga.elites=20", "ga.elites must be in"),
        ("conditions=[A,E]", "unknown condition 'E'; conditions are A, B, C, D"),
        ("executor.kind=cloud", "unknown executor"),
        ("task.variant=moon", "unknown variant 'moon'"),
        ("operators.mutation=magic", "unknown mutation"),
        ("backend=fastest", "unknown backend 'fastest'"),
    ],
)
def test_bad_config_fails_before_anything_runs(tmp_path, override, message):
    result = cli(*campaign_args(tmp_path, override))
    assert result.returncode == 2, result.stderr
    assert message in result.stderr
    assert len(result.stderr.strip().splitlines()) == 1
    assert not (tmp_path / "out").exists() and not (tmp_path / "mlflow.db").exists()


def test_checkpoints_are_json_not_pickle(finished_campaign):
    for ckpt in (finished_campaign / "out").glob("*/*/checkpoint.json"):
        data = json.loads(ckpt.read_text())
        assert data["format"] == "morphoplast-ga-checkpoint/2"


def test_a_checkpoint_of_another_run_is_refused(tmp_path, ga_setup):
    toolbox, task = ga_setup
    serial = make_executor("serial")
    ev = lambda items: serial.map(_fitness_of, [(task, i) for i in items])  # noqa: E731
    run_ga(toolbox, GASettings(population=10, generations=0), 5, ev, tmp_path / "ck.json")
    with pytest.raises(ValueError, match="belongs to another run"):
        run_ga(toolbox, GASettings(population=10, generations=0), 6, ev, tmp_path / "ck.json")


def test_a_checkpoint_of_another_configuration_is_refused_naming_what_changed(tmp_path, ga_setup):
    toolbox, task = ga_setup
    serial = make_executor("serial")
    ev = lambda items: serial.map(_fitness_of, [(task, i) for i in items])  # noqa: E731
    settings, ckpt = GASettings(population=10, generations=0), tmp_path / "ck.json"
    run_ga(toolbox, settings, 5, ev, ckpt, context={"task": "cartpole", "eta": (0.1, 0.2)})
    before = ckpt.read_bytes()
    again = run_ga(toolbox, settings, 5, ev, ckpt, context={"task": "cartpole", "eta": (0.1, 0.2)})
    assert len(again.history) == 1  # the same configuration resumes (tuples read back)
    with pytest.raises(ValueError, match=r"context\.task: 'cartpole' -> 'acrobot'"):
        run_ga(toolbox, settings, 5, ev, ckpt, context={"task": "acrobot", "eta": (0.1, 0.2)})
    assert ckpt.read_bytes() == before  # nothing written


def test_campaign_checkpoints_carry_the_run_configuration(finished_campaign):
    for ckpt in (finished_campaign / "out").glob("*/*/checkpoint.json"):
        context = json.loads(ckpt.read_text())["identity"]["context"]
        assert context["task"] == "cartpole" and context["condition"] == ckpt.parent.parent.name


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def test_campaign_into_a_real_mlflow_server(tmp_path):
    port = _free_port()
    server = subprocess.Popen(
        [
            sys.executable,
            "-m",
            "mlflow",
            "server",
            "--host",
            "127.0.0.1",
            "--port",
            str(port),
            "--backend-store-uri",
            f"sqlite:///{tmp_path / 'server.db'}",
            "--default-artifact-root",
            str(tmp_path / "server-artifacts"),
            "--workers",
            "1",
        ],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )
    uri = f"http://127.0.0.1:{port}"
    try:
        deadline = time.time() + 120
        while time.time() < deadline:
            try:
                MlflowClient(uri).search_experiments()
                break
            except Exception:
                time.sleep(0.5)
        args = [
            "campaign",
            "campaign=cartpole",
            "conditions=[C]",
            "seeds=[1000]",
            "ga.population=10",
            "ga.generations=1",
            "executor=serial",
            "progress=false",
            "compare=false",
            f"out={tmp_path / 'out'}",
            f"tracking_uri={uri}",
        ]
        assert main(args) == 0
        runs = campaign_runs(uri)
        (run,) = runs.values()
        assert [s for s, _ in metric_steps(uri, run.info.run_id, "best_fitness")] == [0, 1]
        assert np.isfinite(run.data.metrics["best_fitness"])
        assert {a.path for a in MlflowClient(uri).list_artifacts(run.info.run_id)} >= {
            "best_genome.json"
        }
    finally:
        server.terminate()
        server.wait(timeout=30)


def test_a_fast_campaign_is_its_own_experiment_and_directory(finished_campaign):
    """backend=fast runs go to the experiment NAME-fast and the directory OUT/fast (keys
    .../fast): the exact campaign's runs and checkpoints stay as they were. Measured on
    this small campaign: every generation's best fitness the exact one's."""
    tmp = finished_campaign
    uri = f"sqlite:///{tmp / 'mlflow.db'}"
    before = final_state(tmp / "out")
    exact = campaign_runs(uri)
    args = [a for a in campaign_args(tmp, "backend=fast") if not a.startswith("seeds=")]
    assert main([*args, "seeds=[1000]", "conditions=[A]"]) == 0
    assert final_state(tmp / "out") == before and campaign_runs(uri).keys() == exact.keys()
    ((key, run),) = campaign_runs(uri, "cartpole_10x10-fast").items()
    assert key == "cartpole_10x10/A/1000/fast" and run.data.params["backend"] == "fast"
    assert run.data.tags["morphoplast.done"] == "true"
    assert (tmp / "out" / "fast" / "A" / "1000" / "checkpoint.json").is_file()
    assert (tmp / "out" / "fast" / "compare").is_dir()
    fast_best = metric_steps(uri, run.info.run_id, "best_fitness")
    exact_best = metric_steps(uri, exact["cartpole_10x10/A/1000"].info.run_id, "best_fitness")
    assert [s for s, _ in fast_best] == [0, 1, 2, 3]
    assert fast_best == exact_best
