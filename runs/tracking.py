"""MLflow bookkeeping: one experiment per campaign or sweep, runs found again by tags.

Default tracking is a SQLite file in the working directory (no server). Any tracking URI
works (``tracking_uri=http://host:5000``). A run is identified by its ``morphoplast.key``
tag, so rerunning a command finds the run it started before, resumes logging where the
MLflow history ends, and skips runs tagged finished.

A new SQLite store is created in a temporary file beside it and moved into place only when
MLflow has finished creating it: MLflow's schema migrations are not transactional on
SQLite, so a command killed while creating the store in place would leave a half-migrated
file that every later run fails on. A store wedged that way (by another tool or an older
version) is named with the way out instead of a SQL traceback.
"""

from __future__ import annotations

import math
import os
import socket
import sqlite3
from collections.abc import Iterable
from contextlib import closing, contextmanager
from pathlib import Path
from typing import Any

import mlflow
from mlflow.entities import Metric, Param
from mlflow.tracking import MlflowClient

from .errors import UsageError

KEY_TAG = "morphoplast.key"
DONE_TAG = "morphoplast.done"


def client_for(uri: str) -> MlflowClient:
    """A client of the store at ``uri``; a new SQLite store is created whole or not at all.

    Raises :class:`UsageError` naming the file when a SQLite store cannot be opened."""
    path = sqlite_path(uri)
    if path is not None:
        prepare_sqlite_store(path)
    mlflow.set_tracking_uri(uri)
    if path is None:
        return MlflowClient(tracking_uri=uri)
    try:
        client = MlflowClient(tracking_uri=uri)
        client.search_experiments(max_results=1)  # open (and check) the store now
    except Exception as exc:  # sqlalchemy / MLflow errors of a store that cannot be used
        first = (str(exc).strip().splitlines() or [type(exc).__name__])[0]
        raise UsageError(
            f"the MLflow store {path} cannot be opened ({first}). If a command was killed "
            "while MLflow was creating or upgrading it, it is half-migrated and cannot be "
            f"repaired in place: move it away (mv {path} {path}.broken) and run the command "
            "again to start a new store, restore it from a backup, or use another "
            "tracking_uri="
        ) from None
    return client


def sqlite_path(uri: str) -> Path | None:
    """The file of a ``sqlite:///file`` tracking URI (None for any other URI)."""
    if not uri.startswith("sqlite:///"):
        return None
    name = uri[len("sqlite:///") :].split("?", 1)[0]
    return Path(name) if name and name != ":memory:" else None


def prepare_sqlite_store(path: Path) -> None:
    """Create the store at ``path`` if it has none; refuse a store whose creation was cut
    short. A store that exists and looks whole is left to MLflow as it is."""
    problem = store_problem(path)
    if problem == "missing":
        _create_store(path, replace=False)
    elif problem == "empty":  # an SQLite file with no tables holds nothing
        _create_store(path, replace=True)
    elif problem is not None:
        raise UsageError(problem)


def store_problem(path: Path) -> str | None:
    """None for a store MLflow can open, "missing" / "empty" for none yet, else a message
    saying what is wrong with the file and the way out."""
    if not path.exists():
        return "missing"
    if path.is_file() and path.stat().st_size == 0:
        return "empty"
    try:
        with closing(sqlite3.connect(path, timeout=30)) as db:
            tables = {r[0] for r in db.execute("SELECT name FROM sqlite_master WHERE type='table'")}
            if not tables:
                return "empty"
            versions = (
                [r[0] for r in db.execute("SELECT version_num FROM alembic_version")]
                if "alembic_version" in tables
                else None
            )
            experiments = _count(db, tables, "experiments")
            runs = _count(db, tables, "runs")
    except sqlite3.DatabaseError as exc:
        return (
            f"the MLflow store {path} is not a readable SQLite database ({exc}); move it away "
            f"(mv {path} {path}.broken) and run the command again, or use another tracking_uri="
        )
    if versions is None:
        reason = "it has tables but no alembic_version table (its schema version)"
    elif len(versions) != 1:
        reason = f"its alembic_version table holds {len(versions)} schema versions, not one"
    elif experiments == 0 and versions[0] != _head_revision():
        # MLflow creates the Default experiment only after the last migration: a store
        # without it, below the current schema, was killed during its creation.
        reason = f"its schema stops at migration {versions[0]} and it has no experiment"
    else:
        return None
    if experiments or runs:
        way_out = (
            f"it holds {experiments} experiment(s) and {runs} run(s): restore it from a "
            f"backup, or move it away (mv {path} {path}.broken) and run the command again to "
            "start a new store"
        )
    else:
        way_out = f"it holds no runs: delete it (rm {path}) and run the command again"
    return (
        f"the MLflow store {path} is half-migrated: {reason}; a command was killed while "
        f"the store was being created and it cannot be repaired in place. "
        f"{way_out[0].upper()}{way_out[1:]} (or use another tracking_uri=)"
    )


def _count(db: sqlite3.Connection, tables: set[str], table: str) -> int:
    return db.execute(f"SELECT COUNT(*) FROM {table}").fetchone()[0] if table in tables else 0


def _head_revision() -> str | None:
    try:
        from mlflow.store.db.utils import _get_latest_schema_revision

        return _get_latest_schema_revision()
    except Exception:  # a private helper: without it, only the checks above apply
        return None


def _temp_prefix(path: Path) -> str:
    return f".{path.name}.creating."


def _create_store(path: Path, replace: bool) -> None:
    """Let MLflow create a store in a temporary file beside ``path``, then move it into
    place: the store at ``path`` is whole or absent whenever the command is killed."""
    path.parent.mkdir(parents=True, exist_ok=True)
    _remove_stale_temps(path)
    tmp = path.with_name(f"{_temp_prefix(path)}{socket.gethostname()}.{os.getpid()}")
    _remove_db(tmp)
    tmp_uri = f"sqlite:///{tmp.resolve()}"
    try:
        MlflowClient(tracking_uri=tmp_uri).search_experiments(max_results=1)
        _close_engine(tmp_uri)
        if replace:
            os.replace(tmp, path)
        else:
            try:
                os.link(tmp, path)  # never replaces a store another command just made
            except FileExistsError:
                pass
            except OSError:  # no hard links on this file system
                if not path.exists():
                    os.replace(tmp, path)
    finally:
        _remove_db(tmp)


def _close_engine(uri: str) -> None:
    """Close MLflow's cached connections to ``uri`` (the temporary file)."""
    try:
        from mlflow.store.tracking.sqlalchemy_store import SqlAlchemyStore

        engine = SqlAlchemyStore._engine_map.pop(uri, None)
    except Exception:
        return
    if engine is not None:
        engine.dispose()


def _remove_db(path: Path) -> None:
    for p in (path, path.with_name(path.name + "-journal")):
        p.unlink(missing_ok=True)


def _remove_stale_temps(path: Path) -> None:
    """Temporary stores left by commands killed on this host (their process is gone)."""
    host = socket.gethostname()
    for tmp in path.parent.glob(_temp_prefix(path) + "*"):
        if tmp.name.endswith("-journal"):
            continue
        owner, _, pid = tmp.name[len(_temp_prefix(path)) :].rpartition(".")
        if owner == host and pid.isdigit() and not _alive(int(pid)):
            _remove_db(tmp)


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


def experiment_id(client: MlflowClient, name: str, artifact_root: str | None = None) -> str:
    exp = client.get_experiment_by_name(name)
    if exp is not None:
        if exp.lifecycle_stage == "deleted":
            client.restore_experiment(exp.experiment_id)
        return exp.experiment_id
    location = Path(artifact_root, name).resolve().as_uri() if artifact_root else None
    return client.create_experiment(name, artifact_location=location)


def find_run(client: MlflowClient, exp_id: str, key: str):
    runs = client.search_runs([exp_id], filter_string=f"tags.`{KEY_TAG}` = '{key}'", max_results=5)
    return runs[0] if runs else None


def open_run(
    client: MlflowClient, exp_id: str, key: str, name: str, tags: dict[str, str] | None = None
):
    """The run tagged ``key`` (reopened if it was interrupted), or a new one."""
    run = find_run(client, exp_id, key)
    if run is None:
        run = client.create_run(exp_id, run_name=name, tags={KEY_TAG: key, **(tags or {})})
    elif run.info.status != "RUNNING":
        client.update_run(run.info.run_id, status="RUNNING")
    return run


def is_done(run) -> bool:
    return run is not None and run.data.tags.get(DONE_TAG) == "true"


def mark_done(client: MlflowClient, run_id: str) -> None:
    client.set_tag(run_id, DONE_TAG, "true")
    client.set_terminated(run_id, status="FINISHED")


def log_params(client: MlflowClient, run_id: str, params: dict[str, Any]) -> None:
    """Log params once; on a resumed run the ones already there are left as they are."""
    existing = client.get_run(run_id).data.params
    new = [Param(k, str(v)[:6000]) for k, v in params.items() if k not in existing]
    for i in range(0, len(new), 100):
        client.log_batch(run_id, params=new[i : i + 100])


def logged_steps(client: MlflowClient, run_id: str, metric: str) -> set[int]:
    return {m.step for m in client.get_metric_history(run_id, metric)}


def log_step_metrics(
    client: MlflowClient, run_id: str, step: int, values: dict[str, Any], timestamp_ms: int = 0
) -> None:
    """One step's metrics in batches of 1000 (MLflow's limit); a GA generation's ~20
    metrics are one batch, i.e. one transaction in the SQL store."""
    metrics = [
        Metric(k, float(v), timestamp_ms, step)
        for k, v in values.items()
        if isinstance(v, int | float) and not isinstance(v, bool) and math.isfinite(v)
    ]
    for i in range(0, len(metrics), 1000):
        client.log_batch(run_id, metrics=metrics[i : i + 1000])


@contextmanager
def active(client: MlflowClient, run_id: str):
    """Make ``run_id`` the fluent API's active run (for log_artifact / log_figure)."""
    with mlflow.start_run(run_id=run_id, log_system_metrics=False):
        yield


def log_files(client: MlflowClient, run_id: str, paths: Iterable[Path], artifact_path=None):
    for path in paths:
        client.log_artifact(run_id, str(path), artifact_path)
