"""The plot: a PNG of the asked pixel size, from finished, unfinished and world-only logs."""

from __future__ import annotations

import argparse
import struct
from pathlib import Path

import numpy as np
import pytest

from pioneer_bridge.commands import plot as plot_cmd
from pioneer_bridge.plot import PlotError, load_run, plot_run, sonar_hits_mm
from pioneer_bridge.runlog import RunLog, SonarMount

from .logbuilders import CYCLE_NS, FRONT_RING, T0_NS, cycle, write_run


def _png_size(path: Path) -> tuple[int, int]:
    data = path.read_bytes()
    assert data[:8] == b"\x89PNG\r\n\x1a\n" and data[12:16] == b"IHDR"
    width, height = struct.unpack(">II", data[16:24])
    return width, height


def test_plot_writes_a_png_of_the_expected_size(tmp_path: Path) -> None:
    log = write_run(tmp_path / "run.mcap", 60)
    out = plot_run(log, tmp_path / "fig.png", width_px=900, height_px=500)
    assert _png_size(out) == (900, 500)


def test_plot_command_default_size(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    log = write_run(tmp_path / "run.mcap", 30, robot_model="p2dx")
    parser = argparse.ArgumentParser()
    plot_cmd.add_parser(parser.add_subparsers())
    args = parser.parse_args(["plot", str(log), "-o", str(tmp_path / "fig.png")])
    assert plot_cmd.run(args) == 0
    assert _png_size(tmp_path / "fig.png") == (1600, 800)
    assert "fig.png" in capsys.readouterr().out
    missing = parser.parse_args(["plot", str(tmp_path / "nope.mcap")])
    assert plot_cmd.run(missing) == 2
    assert "nope.mcap" in capsys.readouterr().err


def test_load_run_reads_cycles_reference_obstacles(tmp_path: Path) -> None:
    run = load_run(write_run(tmp_path / "run.mcap", 25, robot_model="p2dx"))
    assert len(run.cycles) == 25 and not run.recovered
    assert run.reference[0] == (0.0, 0.0, 0.0)
    assert [(o.name, o.known) for o in run.obstacles] == [("wall", True), ("pillar", False)]
    assert run.robot_model == "p2dx"
    assert "mode track -> avoid: obstacle ahead" in [text for _t, text in run.events]


def test_an_unfinished_log_is_plotted_after_recovery_in_memory(tmp_path: Path) -> None:
    log = tmp_path / "crash.mcap"
    data = write_run(tmp_path / "run.mcap", 60, flush_interval_s=0.5).read_bytes()
    log.write_bytes(data[: len(data) // 2])
    run = load_run(log)
    assert run.recovered and 0 < len(run.cycles) < 60
    assert _png_size(plot_run(run, tmp_path / "fig.png", width_px=400, height_px=300)) == (400, 300)


def test_obstacles_come_from_the_attached_world_without_a_channel(
    tmp_path: Path, world_file: Path
) -> None:
    pytest.importorskip("sim.world")
    path = tmp_path / "run.mcap"
    with RunLog(path, world_path=world_file) as log:
        log.write_cycle(cycle(0), T0_NS)
    run = load_run(path)
    assert run.world_name == "world.toml"
    assert [(o.name, o.known, o.circle_mm) for o in run.obstacles] == [
        ("pillar", False, (2000.0, 100.0, 150.0))
    ]
    assert run.robot_model == "p2dx"


def test_sonar_hits_are_placed_in_the_world_frame() -> None:
    mounts = [SonarMount(*FRONT_RING[3])]  # 166, 27 mm, heading 10 deg
    c = cycle(0, x_mm=1000.0, y_mm=2000.0, th_deg=90.0, sonar_mm=[1000.0])
    far = cycle(1, sonar_mm=[6000.0])  # beyond the range: no hit
    hits = sonar_hits_mm([c, far], mounts)
    a = np.radians(10.0)
    sx, sy = 166 + 1000 * np.cos(a), 27 + 1000 * np.sin(a)
    np.testing.assert_allclose(hits, [[1000.0 - sy, 2000.0 + sx]])


def test_a_file_that_is_not_a_log_is_a_plot_error(tmp_path: Path) -> None:
    bad = tmp_path / "bad.mcap"
    bad.write_bytes(b"hello")
    with pytest.raises(PlotError, match="bad.mcap"):
        load_run(bad)
    with pytest.raises(ValueError, match="too small"):
        plot_run(write_run(tmp_path / "r.mcap", 3), tmp_path / "f.png", width_px=10)
    assert CYCLE_NS > 0
