"""``morphoplast reproduce``: the programme's plan, its projection and its confirmation."""

import subprocess
import sys

import pandas as pd
import pytest
from morphoplast.runs.cli import compose
from morphoplast.runs.reproduce import DEFAULT_RATES, SCALES, plan
from morphoplast.runs.reproduce_report import sweep_rows


@pytest.mark.parametrize("scale", sorted(SCALES))
def test_every_step_is_a_valid_command_config(tmp_path, scale):
    steps = plan(scale, tmp_path / scale, f"sqlite:///{tmp_path / 'm.db'}", DEFAULT_RATES)
    names = [s.name for s in steps]
    assert names[:3] == ["pool cartpole", "pool acrobot", "pool control"]
    assert {"sweep primary", "sweep extended", "sweep dose_response", "sweep control"} <= set(names)
    assert names[-3:] == ["campaign cartpole", "campaign acrobot", "campaign acrobot_ns"]
    for step in steps:
        cfg = compose(step.command, step.overrides)  # a wrong key fails here
        assert step.core_seconds > 0
        if step.command == "sweep":
            assert str(cfg.pool).startswith(str(tmp_path / scale / "pools"))
        if step.command == "campaign":
            assert len(cfg.seeds) == SCALES[scale].campaign_seeds
            assert cfg.name.startswith(f"reproduce_{scale}_")


def test_projection_grows_with_scale(tmp_path):
    totals = {
        s: sum(step.core_seconds for step in plan(s, tmp_path, "sqlite:///x.db", DEFAULT_RATES))
        for s in SCALES
    }
    assert totals["smoke"] < 3600 < totals["tenth"] < totals["full"]


def cli(tmp_path, *args):
    return subprocess.run(
        [sys.executable, "-m", "morphoplast.runs.cli", "reproduce", *args],
        capture_output=True,
        text=True,
        cwd=tmp_path,
    )


def test_a_large_scale_asks_for_confirmation_before_any_work(tmp_path):
    result = cli(tmp_path, "scale=full", f"out={tmp_path / 'out'}")
    assert result.returncode == 2
    assert "core-hours (projected)" in result.stdout and "campaign acrobot_ns" in result.stdout
    assert "run again with confirm=true" in result.stderr
    assert not (tmp_path / "out").exists() and not (tmp_path / "mlflow.db").exists()


def test_bad_scale_and_rates_are_named(tmp_path):
    result = cli(tmp_path, "scale=huge")
    assert result.returncode == 2 and "unknown scale 'huge'" in result.stderr
    result = cli(tmp_path, "+rates.warp=1")
    assert result.returncode == 2 and "unknown rate(s) ['warp']" in result.stderr


def test_report_rows_take_ours_from_the_analysis_tables():
    strata = pd.DataFrame(
        {
            "sweep": ["primary", "primary"],
            "condition": ["static", "static"],
            "stratum": ["low_mid", "high_mid"],
            "oracle_gain": [30.0, 60.0],
            "frac_improved": [0.5, 0.9],
        }
    )
    rows = sweep_rows({("primary", "strata"): strata})
    table1 = {
        (r["statistic"], r["stratum"]): r for r in rows if r["section"] == "Table 1 (primary)"
    }
    assert table1["oracle gain", "high_mid"]["ours"] == 60.0
    assert table1["oracle gain", "high_mid"]["published"] == 60.627
    assert table1["% improved", "low_mid"]["ours"] == 50.0  # a share shown as a percentage
    assert table1["oracle gain", "near_perfect"]["ours"] is None  # no such row: ---
    assert table1["capture", "low_mid"]["ours"] is None  # no such column
    assert all(r["ours"] is None for r in rows if r["section"] == "Extended grid")


@pytest.mark.parametrize(
    ("setting", "core_hours", "builds"),
    [("auto", 0.5, False), ("auto", 5.6, True), (True, 0.5, True), (False, 5.6, False)],
)
def test_a_long_programme_builds_the_kernels_first(tmp_path, monkeypatch, setting, core_hours,
                                                   builds):  # fmt: skip
    """compile=auto builds ahead of time above one core-hour, before the first step; a
    build already there is kept, and a failed one leaves the steps to numba's JIT."""
    from morphoplast import _jit
    from morphoplast.runs import compile as compile_module
    from morphoplast.runs import reproduce, reproduce_report

    events = []
    monkeypatch.setattr(reproduce, "plan", lambda *a: [
        reproduce.Step("pool cartpole", "pool", [], core_hours * 3600)])  # fmt: skip
    monkeypatch.setattr(reproduce, "_run_step", lambda step, ex: events.append(step.name))
    monkeypatch.setattr(reproduce_report, "write_report", lambda *a, **k: tmp_path / "r.md")
    monkeypatch.setattr(compile_module, "compile_command", lambda cfg: events.append(
        ("compile", list(cfg.commands))) or 1)  # fmt: skip
    monkeypatch.setattr(_jit, "aot_table", dict)  # no build yet
    monkeypatch.delenv(_jit.DISABLE_ENV, raising=False)
    cfg = compose("reproduce", [f"out={tmp_path}", f"compile={setting}", "confirm=true"])
    assert reproduce.reproduce_command(cfg) == 0
    build = [("compile", ["develop", "evaluate"])] if builds else []
    assert events == [*build, "pool cartpole"]  # a failed build (1): the steps still run
    events.clear()
    monkeypatch.setattr(_jit, "aot_table", lambda: {"a kernel": {(): None}})
    assert reproduce.reproduce_command(cfg) == 0
    assert events == ["pool cartpole"]  # built already: not again


def test_a_bad_compile_setting_fails_before_work(tmp_path):
    result = cli(tmp_path, "compile=maybe", f"out={tmp_path / 'out'}")
    assert result.returncode == 2 and "compile must be auto, true or false" in result.stderr
    assert not (tmp_path / "out").exists()
