"""``morphoplast develop`` / ``show``: golden records through the command line, bad input."""

import gzip
import json
import subprocess
import sys

import pytest
from golden import GOLDEN_DIR, load_golden
from morphoplast.runs.cli import main


def run_cli(*args):
    return subprocess.run(
        [sys.executable, "-m", "morphoplast.runs.cli", *args], capture_output=True, text=True
    )


def test_develop_jsonl_with_bad_lines_in_place(tmp_path):
    golden = load_golden("cartpole_networks")[:4]
    lines = [
        json.dumps(golden[0]),
        json.dumps({"genome": golden[1]["genome"]}),
        "{not json",
        json.dumps(golden[2]["genome"] | {"diffusion_rate": 3.0}),
        json.dumps(golden[3]["genome"]),
    ]
    src = tmp_path / "in.jsonl"
    src.write_text("\n".join(lines) + "\n")
    out = tmp_path / "out.jsonl"
    assert main(["develop", f"input={src}", f"out={out}", "task=cartpole"]) == 1
    rows = [json.loads(x) for x in out.read_text().splitlines()]
    assert len(rows) == 5
    assert rows[2]["line"] == 3 and "malformed JSON" in rows[2]["error"]
    assert rows[3]["line"] == 4 and "diffusion_rate" in rows[3]["error"]
    for row, want in zip(
        [rows[0], rows[1], rows[4]], [golden[0], golden[1], golden[3]], strict=True
    ):
        for field in (
            "n_neurons",
            "n_edges",
            "neuron_ids",
            "edges",
            "diameter",
            "thinking_steps",
            "input_ids",
            "output_ids",
        ):
            assert row[field] == want[field], field


def test_develop_single_pretty_printed_genome_for_acrobot(tmp_path):
    rec = load_golden("acrobot_networks")[0]
    src = tmp_path / "g.json"
    src.write_text(json.dumps(rec["genome"], indent=2))
    out = tmp_path / "out.jsonl"
    assert main(["develop", f"input={src}", f"out={out}", "task=acrobot"]) == 0
    (row,) = [json.loads(x) for x in out.read_text().splitlines()]
    assert row["input_ids"] == rec["input_ids"] and row["output_ids"] == rec["output_ids"]


def test_develop_reads_the_gzip_free_golden_file_whole(tmp_path):
    src = tmp_path / "pool.jsonl"
    with gzip.open(GOLDEN_DIR / "cartpole_networks.jsonl.gz", "rt") as fh:
        src.write_text(fh.read())
    out = tmp_path / "out.jsonl"
    assert main(["develop", f"input={src}", f"out={out}"]) == 0
    rows = [json.loads(x) for x in out.read_text().splitlines()]
    assert [r["edges"] for r in rows] == [g["edges"] for g in load_golden("cartpole_networks")]


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["task=walker"], "unknown task 'walker'"),
        (["colour=red"], "Could not override 'colour'"),
        ([], "missing required option"),
    ],
)
def test_bad_command_lines_fail_before_work(tmp_path, args, message):
    out = tmp_path / "never.jsonl"
    base = [f"input={tmp_path / 'none.json'}"] + ([f"out={out}"] if args else [])
    result = run_cli("develop", *base, *args)
    assert result.returncode == 2
    assert message in result.stderr
    assert len(result.stderr.strip().splitlines()) == 1
    assert not out.exists()


def test_missing_input_file(tmp_path):
    result = run_cli("develop", f"input={tmp_path / 'nope.json'}", f"out={tmp_path / 'o'}")
    assert result.returncode == 2 and "input file not found" in result.stderr


def test_existing_output_survives_a_failed_run(tmp_path):
    out = tmp_path / "out.jsonl"
    out.write_text("precious\n")
    result = run_cli("develop", f"input={tmp_path / 'nope.json'}", f"out={out}")
    assert result.returncode == 2
    assert out.read_text() == "precious\n"


def test_unknown_command():
    result = run_cli("frobnicate")
    assert result.returncode == 2 and "unknown command" in result.stderr


def test_show_writes_a_png(tmp_path):
    src = tmp_path / "g.json"
    src.write_text(json.dumps(load_golden("cartpole_networks")[0]))
    out = tmp_path / "dev.png"
    assert main(["show", f"input={src}", f"out={out}"]) == 0
    assert out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert out.stat().st_size > 20_000
