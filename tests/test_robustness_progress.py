"""Off a terminal (nohup, a job log, a pipe) progress is a plain line every
MORPHOPLAST_PROGRESS_INTERVAL seconds, for pools, sweeps and campaigns."""

import os
import re
import subprocess
import sys
import threading

import pytest
from morphoplast.runs.progress import CampaignProgress, ChunkProgress, Heartbeat


def cli(*args, interval="0.01"):
    env = dict(os.environ, MORPHOPLAST_PROGRESS_INTERVAL=interval)
    return subprocess.run(
        [sys.executable, "-m", "morphoplast.runs.cli", *args],
        capture_output=True,  # stdout and stderr are pipes, not a terminal
        text=True,
        env=env,
    )


def test_a_pool_into_a_pipe_prints_progress_lines(tmp_path):
    result = cli("pool", "n_seeds=40", "chunk=10", "executor=serial", f"out={tmp_path / 'p'}")
    assert result.returncode == 0, result.stderr
    lines = [line for line in result.stderr.splitlines() if line.startswith("pool: ")]
    assert len(lines) >= 2, result.stderr  # periodic lines, then the final one
    for line in lines:
        assert re.match(r"pool: [0-4]/4 parts \(\d+%\), \S+ elapsed", line), line
    assert lines[-1].startswith("pool: 4/4 parts (100%)") and lines[-1].endswith("- done")
    assert "\r" not in result.stderr and "it/s" not in result.stderr  # no bar off a terminal


def test_a_pool_by_valid_networks_counts_networks(tmp_path):
    result = cli("pool", "n_valid=6", "chunk=10", "executor=serial", f"out={tmp_path / 'p'}")
    assert result.returncode == 0, result.stderr
    lines = [line for line in result.stderr.splitlines() if line.startswith("pool: ")]
    assert lines[-1].startswith("pool: 6/6 valid networks (100%)")


def test_a_campaign_into_a_pipe_prints_progress_lines(tmp_path):
    result = cli(
        "campaign", "campaign=demo", "conditions=[A]", "seeds=[1000]", "ga.population=10",
        "ga.generations=2", "executor=serial", "compare=false", f"out={tmp_path / 'out'}",
        f"tracking_uri=sqlite:///{tmp_path / 'mlflow.db'}",
        f"artifact_root={tmp_path / 'artifacts'}",
    )  # fmt: skip
    assert result.returncode == 0, result.stderr
    lines = [line for line in result.stderr.splitlines() if line.startswith("campaign: ")]
    assert lines, result.stderr
    assert all(re.search(r"\d+\.\d eval/s, \S+ elapsed$", line) for line in lines)
    assert any("run A-1000: generation" in line for line in lines), lines
    assert "run A-1000: generation 2, best fitness" in result.stderr  # the per-run line


def test_a_bad_interval_fails_before_work(tmp_path):
    result = cli("pool", "n_seeds=10", f"out={tmp_path / 'p'}", interval="soon")
    assert result.returncode == 2
    assert "MORPHOPLAST_PROGRESS_INTERVAL must be a positive number of seconds" in result.stderr
    assert not (tmp_path / "p").exists()


def test_the_heartbeat_repeats_until_stopped():
    said, three = [], threading.Event()

    def describe():
        said.append(len(said))
        if len(said) == 3:
            three.set()
        return f"line {len(said)}"

    class Sink:
        def __init__(self):
            self.text = []

        def write(self, s):
            self.text.append(s)

        def flush(self):
            pass

    sink = Sink()
    beat = Heartbeat(describe, 0.001, sink).start()
    assert three.wait(30)
    beat.stop()
    n = len(said)
    assert n >= 3 and "".join(sink.text).startswith("line 1\nline 2\nline 3\n")
    assert not beat._thread.is_alive() and len(said) == n  # stopped means stopped


def test_progress_lines_say_what_is_done(capsys, monkeypatch):
    monkeypatch.setenv("MORPHOPLAST_PROGRESS_INTERVAL", "3600")  # no periodic line here
    with ChunkProgress("sweep primary", 8, initial=2) as progress:
        progress.update(3)
        assert progress.line().startswith("sweep primary: 5/8 parts (62%), ")
        assert "left" in progress.line()
    assert capsys.readouterr().err.startswith("sweep primary: 5/8 parts (62%)")
    with CampaignProgress(3, 10, enabled=True) as campaign:
        campaign.skip("A-1000")
        campaign.start_run("B-1000", 200)
        campaign.generation({"generation": 57, "best_fitness": 0.5, "evaluations": 10})
        assert campaign.line().startswith(
            "campaign: 1/3 runs done; run B-1000: generation 57/200, best 0.5000; "
        )


@pytest.mark.parametrize("value", ["0", "-1", "nan", "x"])
def test_the_interval_must_be_positive(monkeypatch, value):
    from morphoplast.runs.errors import UsageError
    from morphoplast.runs.progress import progress_interval

    monkeypatch.setenv("MORPHOPLAST_PROGRESS_INTERVAL", value)
    with pytest.raises(UsageError):
        progress_interval()
