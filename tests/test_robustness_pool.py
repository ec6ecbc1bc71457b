"""``morphoplast pool n_valid=K``: seeds in order until K networks are valid, resumable."""

import json

import pandas as pd
import pytest
from morphoplast.runs.cli import main

START = 3_000_000
COMMON = ["pool", "chunk=7", "executor=serial"]


@pytest.fixture(scope="module")
def seeds_pool(tmp_path_factory):
    out = tmp_path_factory.mktemp("pool") / "by_seeds"
    assert main([*COMMON, "n_seeds=140", f"out={out}"]) == 0
    pool = pd.read_parquet(out).sort_values("network_id").reset_index(drop=True)
    assert len(pool) > 25, "the larger pool has more than 20 valid networks"
    return pool


def _read(out):
    return pd.read_parquet(out).sort_values("network_id").reset_index(drop=True)


def test_n_valid_is_the_first_valid_networks_in_seed_order(tmp_path, seeds_pool):
    out = tmp_path / "by_valid"
    assert main([*COMMON, "n_valid=20", f"out={out}"]) == 0
    pool = _read(out)
    assert len(pool) == 20
    pd.testing.assert_frame_equal(pool, seeds_pool.iloc[:20].reset_index(drop=True))
    last = int(pool.network_id.iloc[-1])
    manifest = json.loads((out / "_manifest.json").read_text())
    assert manifest["complete"] and manifest["n_seeds"] == last + 1
    assert manifest["settings"]["n_valid"] == 20 and "n_seeds" not in manifest["settings"]
    # the last seed sampled is a valid network: no seed after it was looked at
    assert pool.seed.iloc[-1] == START + last


def test_n_valid_resumes_after_lost_parts_and_keeps_a_finished_pool(tmp_path, seeds_pool):
    out = tmp_path / "by_valid"
    assert main([*COMMON, "n_valid=20", f"out={out}"]) == 0
    before = _read(out)
    parts = sorted(out.glob("part-*.parquet"))
    assert len(parts) >= 3
    for part in parts[-2:]:  # as if killed before the last two parts were written
        part.unlink()
    assert main([*COMMON, "n_valid=20", f"out={out}"]) == 0
    pd.testing.assert_frame_equal(_read(out), before)
    assert sorted(p.name for p in out.glob("part-*.parquet")) == [p.name for p in parts]
    stamps = {p.name: p.stat().st_mtime_ns for p in parts}
    assert main([*COMMON, "n_valid=20", f"out={out}"]) == 0
    assert {p.name: p.stat().st_mtime_ns for p in out.glob("part-*.parquet")} == stamps
    assert main([*COMMON, "n_valid=21", f"out={out}"]) == 2  # another dataset: refused


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["n_valid=10", "n_seeds=100"], "not both"),
        (["n_valid=0"], "pool.n_valid must be >= 1"),
        (["n_valid=5", "control.enabled=true"], "n_valid= applies to sampled pools"),
    ],
)
def test_bad_n_valid_fails_before_work(tmp_path, capsys, args, message):
    out = tmp_path / "pool"
    assert main([*COMMON, *args, f"out={out}"]) == 2
    assert message in capsys.readouterr().err
    assert not out.exists()
