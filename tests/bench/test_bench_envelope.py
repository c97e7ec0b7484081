"""`bench --envelope FILE`: the [envelope] and [detour] tables of a daemon configuration file
reach every run, in-process and in the daemon's configuration for --hil, as `--no-detours` does;
a bad file is refused with its name and what is wrong."""

from __future__ import annotations

import json
import tomllib
from pathlib import Path
from typing import Any

import pytest

from pioneer_bridge.bench.hil import daemon_config
from pioneer_bridge.config import parse_config
from pioneer_bridge.cycle.blocked import DetourRules
from pioneer_bridge.envelope import EnvelopeConfig

from .test_suite_end_to_end import LINE_WITH_BOX, main  # a line past a box; the bench verb


def _run(tmp_path: Path, name: str, *extra: str) -> tuple[dict[str, Any], dict[str, Any]]:
    world = tmp_path / "line-box.toml"
    world.write_text(LINE_WITH_BOX)
    out = tmp_path / name
    argv = ["bench", "--world", str(world), "--controllers", "default", "--plots", "none",
            "--no-logs", "--out", str(out), *extra]
    assert main(argv) == 0
    row = json.loads((out / "results.json").read_text())[0]
    details = json.loads((out / "details.json").read_text())[0]
    return row, details


def _file(tmp_path: Path, text: str, name: str = "envelope.toml") -> str:
    path = tmp_path / name
    path.write_text(text)
    return str(path)


def test_the_files_envelope_is_the_one_every_run_uses(tmp_path: Path) -> None:
    default, default_details = _run(tmp_path, "default")
    assert default_details["envelope_interventions"] > 0  # the box is in the way
    off, off_details = _run(tmp_path, "off", "--envelope",
                            _file(tmp_path, "[envelope]\nenabled = false\n"))
    assert off_details["envelope_interventions"] == 0
    no_envelope, _ = _run(tmp_path, "no-envelope", "--no-envelope")
    assert off == no_envelope
    # A margin of 250 mm: the body keeps about that from the box all the way past it (the
    # sonar memory's own error, docs/envelope.md, lets it come a little nearer: 233 mm on the
    # detour round the box that this margin takes), against about 100 with the default.
    wide, _ = _run(tmp_path, "wide", "--envelope",
                   _file(tmp_path, "[envelope]\nmargin_mm = 250\n"))
    assert default["min_clearance_mm"] < 150.0 < 225.0 < wide["min_clearance_mm"]


def test_the_detour_rules_come_from_the_file_or_the_switch(tmp_path: Path) -> None:
    # At a margin of 250 mm the box closes the way past it and the robot is sent round it.
    wide = "[envelope]\nmargin_mm = 250\n"
    _, sent_round = _run(tmp_path, "wide", "--envelope", _file(tmp_path, wide))
    assert sent_round["detours"] >= 1
    _, switched_off = _run(tmp_path, "wide-no-detours", "--envelope", _file(tmp_path, wide),
                           "--no-detours")
    off_in_file = _file(tmp_path, wide + "[detour]\nenabled = false\n", "no-detours.toml")
    _, off_by_file = _run(tmp_path, "wide-off-in-file", "--envelope", off_in_file)
    assert switched_off["detours"] == off_by_file["detours"] == 0
    late = _file(tmp_path, wide + "[detour]\nafter_s = 30.0\n", "late.toml")
    _, waited = _run(tmp_path, "wide-late", "--envelope", late)
    assert waited["cycles"] > sent_round["cycles"]  # held at the box 30 s before the detour
    _, default = _run(tmp_path, "default")
    assert default["detours"] == 0  # the default margin passes the box


@pytest.mark.hil
def test_a_hil_run_detours_as_told_and_is_measured_against_the_path_given(tmp_path: Path) -> None:
    from pioneer_bridge.bench.controllers import build_reference
    from pioneer_bridge.bench.hil import read_topic, trace_from_cycles
    from pioneer_bridge.bench.metrics import compute_metrics
    from pioneer_bridge.bench.runner import reference_array, time_limit_for
    from sim.world import load_world

    # The line past the box, 3 m longer: a free stretch after it, whose error is measured.
    world = tmp_path / "long-line-box.toml"
    world.write_text(LINE_WITH_BOX.replace("to = [3000.0, 0.0]", "to = [6000.0, 0.0]"))
    wide = _file(tmp_path, "[envelope]\nmargin_mm = 250\n")

    def hil(name: str, *extra: str) -> tuple[dict[str, Any], dict[str, Any]]:
        out = tmp_path / name
        assert main(["bench", "--world", str(world), "--controllers", "default", "--plots",
                     "none", "--out", str(out), "--envelope", wide, "--hil", "--speed", "10",
                     *extra]) == 0
        return (json.loads((out / "results.json").read_text())[0],
                json.loads((out / "details.json").read_text())[0])

    row, details = hil("hil")
    assert details["detours"] >= 1 and row["contacts"] == 0
    assert isinstance(details["emulator_slipped_s"], float)  # read off the emulator's log
    log = tmp_path / "hil" / "long-line-box-default.mcap"
    references = read_topic(log, "/pioneer/reference")
    assert len(references) == details["detours"] + 1
    # The figures are the ones against the world's own path, not against the detour.
    loaded = load_world(world)
    given = reference_array(build_reference(loaded, "default"))
    trace = trace_from_cycles(read_topic(log, "/pioneer/cycle"))
    expected = compute_metrics(trace, given, loaded.obstacles, time_limit_s=time_limit_for(given))
    assert expected.rms_mm is not None  # there is a free stretch to measure
    for key in ("rms_mm", "max_mm", "tracking_error_pct", "rejoin_mm", "completed"):
        assert row[key] == expected.result_row("long-line-box", "default")[key], key
    _, off = hil("hil-off", "--no-detours")
    assert off["detours"] == 0


def test_a_bad_detour_table_is_refused_with_its_name_and_the_problem(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    path = _file(tmp_path, "[detour]\nafter_s = 0\n")
    assert main(["bench", "--envelope", path, "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err
    assert path in err and "[detour] after_s" in err


def test_a_daemon_configuration_file_gives_its_envelope_and_nothing_else(tmp_path: Path) -> None:
    # The robot's own file: the other tables are checked as the daemon checks them, not used.
    robot = _file(tmp_path, '[link]\nconnect = "serial:///dev/ttyUSB0"\nlink_lost_s = 5.0\n'
                            '[envelope]\nmargin_mm = 250\n', "robot.toml")
    wide = _file(tmp_path, "[envelope]\nmargin_mm = 250\n", "wide.toml")
    def outcome(name: str, *extra: str) -> tuple[dict[str, Any], int]:
        row, details = _run(tmp_path, name, *extra)  # details carry the wall time: not those
        return row, details["envelope_interventions"]

    from_robot = outcome("robot", "--envelope", robot)
    assert from_robot[0]["min_clearance_mm"] > 225.0  # the file's margin, not the default
    assert from_robot == outcome("wide", "--envelope", wide)
    no_table = _file(tmp_path, "[link]\nlink_lost_s = 5.0\n", "no-table.toml")
    assert outcome("no-table", "--envelope", no_table) == outcome("defaults")


@pytest.mark.parametrize(("text", "problem"), [
    ("[envelope]\nmargin = 50\n", "[envelope] margin: unknown key"),
    ("[envelope]\nmargin_mm = -5\n", "[envelope] margin_mm: must be >= 0, got -5"),
    ("[envelope]\nmargin_mm = 120\n[link]\nlink_lost = 5\n", "[link] link_lost: unknown key"),
    ("[envelope\n", "TOML syntax error"),
])
def test_a_bad_envelope_file_is_refused_with_its_name_and_the_problem(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], text: str, problem: str
) -> None:
    path = _file(tmp_path, text)
    assert main(["bench", "--envelope", path, "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err
    assert path in err and problem in err
    assert not (tmp_path / "o" / "results.json").exists()


def test_a_missing_file_and_both_switches_are_refused(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    missing = str(tmp_path / "absent.toml")
    assert main(["bench", "--envelope", missing, "--out", str(tmp_path / "o")]) == 2
    assert f"{missing}: configuration file not found" in capsys.readouterr().err
    path = _file(tmp_path, "[envelope]\nmargin_mm = 120\n")
    assert main(["bench", "--envelope", path, "--no-envelope", "--out",
                 str(tmp_path / "o")]) == 2
    assert "--envelope and --no-envelope" in capsys.readouterr().err


def test_the_hil_daemon_is_configured_with_the_same_envelope(tmp_path: Path) -> None:
    for envelope in (EnvelopeConfig(), EnvelopeConfig(enabled=False),
                     EnvelopeConfig(margin_mm=120.0, carve_mm=25.0, memory_points=300)):
        text = daemon_config(envelope)
        parsed = parse_config(tomllib.loads(text), tmp_path / "bench-config.toml")
        assert parsed.envelope == envelope
    assert "[envelope]" not in daemon_config(EnvelopeConfig())  # the defaults: nothing set
    for rules in (DetourRules(enabled=False), DetourRules(after_s=6.0, back_mm=300.0)):
        parsed = parse_config(tomllib.loads(daemon_config(EnvelopeConfig(), rules)),
                              tmp_path / "bench-config.toml")
        assert parsed.detour == rules
    assert "[detour]" not in daemon_config(EnvelopeConfig(), DetourRules())
