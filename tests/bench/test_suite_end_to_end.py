"""A tiny suite run end to end in-process through the CLI verb: files and keys, not figures.

The benchmark's figures are reported, never asserted; this checks that a run produces
results.json with exactly the issue's keys and sane types, and a log and figure per run.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import pytest

from pioneer_bridge.bench.metrics import RESULT_KEYS
from pioneer_bridge.commands import bench


def main(argv: list[str]) -> int:
    """The `bench` verb as pioneer_bridge.cli dispatches it (only this verb is loaded, so a
    half-built sibling verb cannot fail these tests)."""
    parser = argparse.ArgumentParser(prog="pioneer-bridge")
    bench.add_parser(parser.add_subparsers(dest="verb", required=True))
    return bench.run(parser.parse_args(argv))


LINE_WITH_BOX = """
[robot]
model = "p2de"
start = [0.0, 0.0, 0.0]

[path]
kind = "line"
from = [0.0, 0.0]
to = [3000.0, 0.0]

[[obstacles]]
kind = "box"
min = [1400.0, -150.0]
max = [1700.0, 150.0]
known = false
"""

SHORT_ARC = """
[robot]
model = "p2de"
start = [0.0, 0.0, 20.0]

[path]
kind = "circle"
center = [0.0, 1500.0]
radius = 1500.0
sweep_deg = 90.0
"""


@pytest.fixture()
def worlds(tmp_path: Path) -> list[Path]:
    a = tmp_path / "line-box.toml"
    a.write_text(LINE_WITH_BOX)
    b = tmp_path / "arc.toml"
    b.write_text(SHORT_ARC)
    return [a, b]


def test_tiny_suite_writes_results_logs_and_figures(
    worlds: list[Path], tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "out"
    argv = ["bench", "--world", *map(str, worlds), "--controllers", "default,pure-pursuit"]
    code = main([*argv, "--out", str(out), "--jobs", "1"])
    assert code == 0
    rows = json.loads((out / "results.json").read_text())
    assert len(rows) == 4
    for row in rows:
        assert tuple(row) == RESULT_KEYS
        assert row["scenario"] in ("line-box", "arc")
        assert row["controller"] in ("default", "pure-pursuit")
        assert isinstance(row["completed"], bool)
        for key in ("contacts", "encountered", "avoided"):
            assert isinstance(row[key], int) and row[key] >= 0
        assert isinstance(row["time_s"], float) and row["time_s"] > 0
        for key in ("rms_mm", "max_mm", "tracking_error_pct", "rejoin_mm", "min_clearance_mm"):
            assert row[key] is None or isinstance(row[key], float)
        stem = out / f"{row['scenario']}-{row['controller']}"
        assert stem.with_suffix(".mcap").stat().st_size > 0
        assert stem.with_suffix(".png").read_bytes()[:4] == b"\x89PNG"
    details = json.loads((out / "details.json").read_text())
    assert [(d["scenario"], d["controller"]) for d in details] == [
        (r["scenario"], r["controller"]) for r in rows
    ]
    assert all(d["error"] is None and d["cycles"] > 0 for d in details)
    by = {(r["scenario"], r["controller"]): r for r in rows}
    # The box sits on the line: encountered by both; the baseline never passes it.
    assert by[("line-box", "pure-pursuit")]["encountered"] == 1
    assert by[("line-box", "pure-pursuit")]["avoided"] == 0
    assert by[("arc", "default")]["encountered"] == 0
    table = capsys.readouterr().out
    assert "default" in table and "pure-pursuit" in table


def test_the_log_carries_the_daemons_cycle_channel(worlds: list[Path], tmp_path: Path) -> None:
    from mcap.reader import make_reader

    out = tmp_path / "out"
    argv = ["bench", "--world", str(worlds[1]), "--controllers", "default", "--plots", "none"]
    assert main([*argv, "--out", str(out)]) == 0
    with (out / "arc-default.mcap").open("rb") as f:
        reader = make_reader(f)
        cycles = [json.loads(m.data) for _, _, m in reader.iter_messages(topics=["/pioneer/cycle"])]
    from pioneer_bridge.logs.record import CYCLE_FIELDS

    assert cycles and set(cycles[0]) == set(CYCLE_FIELDS)
    assert cycles[-1]["mode"] in ("done", "track", "avoid", "stop")


def test_bad_world_and_controller_are_refused(tmp_path: Path) -> None:
    bad = tmp_path / "bad.toml"
    bad.write_text("[robot]\nstart = [0, 0]\n")
    assert main(["bench", "--world", str(bad), "--out", str(tmp_path / "o")]) == 2
    assert main(["bench", "--controllers", "nope", "--out", str(tmp_path / "o")]) == 2


SHORT_LINE = """
[robot]
model = "p2de"
start = [0.0, 0.0, 0.0]

[path]
kind = "line"
from = [0.0, 0.0]
to = [1500.0, 0.0]
"""


@pytest.mark.hil
def test_hil_mode_runs_the_daemon_against_the_emulator(tmp_path: Path) -> None:
    world = tmp_path / "short-line.toml"
    world.write_text(SHORT_LINE)
    out = tmp_path / "out"
    argv = ["bench", "--hil", "--world", str(world), "--controllers", "default,pure-pursuit"]
    assert main([*argv, "--speed", "20", "--plots", "none", "--out", str(out)]) == 0
    rows = json.loads((out / "results.json").read_text())
    assert [(r["scenario"], r["controller"]) for r in rows] == [("short-line", "default")]
    assert tuple(rows[0]) == RESULT_KEYS
    assert isinstance(rows[0]["completed"], bool) and rows[0]["contacts"] == 0
    assert (out / "short-line-default.mcap").stat().st_size > 0
    assert (out / "short-line-default.truth.mcap").stat().st_size > 0


def test_the_runs_that_miss_a_goal_are_listed_and_counted_by_goal(
    worlds: list[Path], tmp_path: Path, capsys: pytest.CaptureFixture[str],
    monkeypatch: pytest.MonkeyPatch
) -> None:
    # Whichever figures the two runs give (shortfalls has its own tests), say both passed an
    # obstacle too close and one of them also tracked badly: the listing and its tally.
    from pioneer_bridge.bench import cli

    def fake_shortfalls(row: dict[str, object], rejoined: bool = True) -> dict[str, str]:
        missed = {"clearance": "clearance 83 mm < 100"}
        if row["scenario"] == "arc":
            missed["RMS"] = "RMS 31.5 mm > 25"
        return missed

    monkeypatch.setattr(cli, "shortfalls", fake_shortfalls)
    code = main(["bench", "--world", *map(str, worlds), "--controllers", "default",
                 "--out", str(tmp_path / "out"), "--jobs", "1", "--plots", "none"])
    assert code == 0
    out = capsys.readouterr().out
    assert "default: 2 run(s) miss the goals (clearance 2, RMS 1):" in out
    assert "  arc: clearance 83 mm < 100, RMS 31.5 mm > 25 [" in out
