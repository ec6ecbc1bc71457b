"""MLflow bookkeeping: one experiment per campaign or sweep, runs found again by tags.

Default tracking is a SQLite file in the working directory (no server). Any tracking URI
works (``tracking_uri=http://host:5000``). A run is identified by its ``morphoplast.key``
tag, so rerunning a command finds the run it started before, resumes logging where the
MLflow history ends, and skips runs tagged finished.
"""

from __future__ import annotations

import math
from collections.abc import Iterable
from contextlib import contextmanager
from pathlib import Path
from typing import Any

import mlflow
from mlflow.entities import Metric, Param
from mlflow.tracking import MlflowClient

KEY_TAG = "morphoplast.key"
DONE_TAG = "morphoplast.done"


def client_for(uri: str) -> MlflowClient:
    mlflow.set_tracking_uri(uri)
    return MlflowClient(tracking_uri=uri)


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
