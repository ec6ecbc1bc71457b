"""The MLflow SQLite store survives a kill at any moment of its creation, and a store
whose creation was cut short (by another tool) is named with the way out."""

import os
import random
import signal
import sqlite3
import subprocess
import sys
import time

import pytest
from mlflow.tracking import MlflowClient
from morphoplast.runs import tracking
from morphoplast.runs.cli import main
from morphoplast.runs.errors import UsageError

CREATE = """
import sys
from morphoplast.runs import tracking
print("ready", flush=True)
tracking.client_for(sys.argv[1])
print("done", flush=True)
"""


def _tables(path):
    with sqlite3.connect(path) as db:
        return {r[0] for r in db.execute("SELECT name FROM sqlite_master WHERE type='table'")}


def test_killed_while_creating_the_store_then_a_normal_run_works(tmp_path):
    db = tmp_path / "mlflow.db"
    uri = f"sqlite:///{db}"
    rng = random.Random()
    for _ in range(4):
        proc = subprocess.Popen(
            [sys.executable, "-c", CREATE, uri],
            stdout=subprocess.PIPE,
            stderr=subprocess.DEVNULL,
            text=True,
        )
        assert proc.stdout.readline().strip() == "ready"
        time.sleep(rng.uniform(0.0, 2.5))  # somewhere in the store's creation (~2 s here)
        proc.send_signal(signal.SIGKILL)
        proc.wait()
        proc.stdout.close()
        # whatever the moment: no store yet, or a whole one
        assert not db.exists() or tracking.store_problem(db) is None
    client = tracking.client_for(uri)
    exp = tracking.experiment_id(client, "after-kills", str(tmp_path / "artifacts"))
    run = tracking.open_run(client, exp, "k", "run")
    tracking.log_step_metrics(client, run.info.run_id, 0, {"x": 1.0})
    again = MlflowClient(tracking_uri=uri)
    assert [m.value for m in again.get_metric_history(run.info.run_id, "x")] == [1.0]
    assert not list(tmp_path.glob(".mlflow.db.creating.*")), "killed creations are tidied"


def test_a_store_is_created_in_a_temporary_file_and_moved_into_place(tmp_path, monkeypatch):
    """While MLflow migrates, the real path does not exist yet."""
    db = tmp_path / "sub" / "mlflow.db"
    seen = []
    real = MlflowClient.__init__

    def spy(self, tracking_uri=None, *args, **kwargs):
        seen.append((tracking_uri, db.exists()))
        real(self, tracking_uri, *args, **kwargs)

    monkeypatch.setattr(MlflowClient, "__init__", spy)
    tracking.client_for(f"sqlite:///{db}")
    first_uri, existed = seen[0]
    assert ".mlflow.db.creating." in first_uri and not existed
    assert tracking.store_problem(db) is None
    assert sorted(p.name for p in db.parent.iterdir()) == ["mlflow.db"]


@pytest.fixture(scope="module")
def whole_store(tmp_path_factory):
    db = tmp_path_factory.mktemp("store") / "mlflow.db"
    client = tracking.client_for(f"sqlite:///{db}")
    exp = tracking.experiment_id(client, "e")
    tracking.open_run(client, exp, "key", "run")
    return db.read_bytes()


def _damaged(tmp_path, whole_store, sql):
    db = tmp_path / "mlflow.db"
    db.write_bytes(whole_store)
    with sqlite3.connect(db) as con:
        con.executescript(sql)
    return db


@pytest.mark.parametrize(
    ("sql", "reason", "way_out"),
    [
        ("DROP TABLE alembic_version;", "no alembic_version table", "mv {db} {db}.broken"),
        ("DELETE FROM alembic_version;", "holds 0 schema versions", "mv {db} {db}.broken"),
        # as left by a kill during MLflow's migrations: later DDL applied, version behind,
        # no experiment yet
        (
            "UPDATE alembic_version SET version_num = 'c48cb773bb87';"
            "DELETE FROM runs; DELETE FROM experiment_tags; DELETE FROM experiments;",
            "stops at migration c48cb773bb87",
            "rm {db}",
        ),
    ],
)
def test_a_half_migrated_store_is_named_with_the_way_out(
    tmp_path, whole_store, sql, reason, way_out
):
    db = _damaged(tmp_path, whole_store, sql)
    before = db.read_bytes()
    with pytest.raises(UsageError) as err:
        tracking.client_for(f"sqlite:///{db}")
    message = str(err.value)
    assert f"MLflow store {db} is half-migrated" in message
    assert reason in message and way_out.format(db=db) in message
    assert db.read_bytes() == before, "the store is not touched"


def test_a_campaign_reports_a_wedged_store_in_one_line_before_work(tmp_path, whole_store, capsys):
    db = _damaged(tmp_path, whole_store, "DROP TABLE alembic_version;")
    args = ["campaign", "campaign=demo", "seeds=[1000]", "ga.population=10", "ga.generations=1"]
    args += ["executor=serial", "progress=false", "compare=false", f"out={tmp_path / 'out'}"]
    assert main([*args, f"tracking_uri=sqlite:///{db}"]) == 2
    err = capsys.readouterr().err
    assert err.startswith(f"morphoplast campaign: the MLflow store {db} is half-migrated")
    assert len(err.strip().splitlines()) == 1
    assert not (tmp_path / "out").exists()


def test_a_file_that_is_not_a_database_is_named(tmp_path):
    db = tmp_path / "mlflow.db"
    db.write_text("not a database at all " * 100)
    with pytest.raises(UsageError, match=f"MLflow store {db} is not a readable SQLite database"):
        tracking.client_for(f"sqlite:///{db}")
    assert db.read_text().startswith("not a database")


def test_an_empty_file_becomes_a_store(tmp_path):
    db = tmp_path / "mlflow.db"
    db.touch()
    tracking.client_for(f"sqlite:///{db}")
    assert "experiments" in _tables(db) and tracking.store_problem(db) is None


def test_sqlite_paths():
    assert str(tracking.sqlite_path("sqlite:///mlflow.db")) == "mlflow.db"
    assert str(tracking.sqlite_path("sqlite:////abs/m.db")) == "/abs/m.db"
    assert tracking.sqlite_path("sqlite:///:memory:") is None
    assert tracking.sqlite_path("http://host:5000") is None
    assert tracking.sqlite_path("file://" + os.sep + "mlruns") is None
