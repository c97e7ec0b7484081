"""The plot: a PNG of the asked pixel size from finished, unfinished and world-only logs; every
path of a run; several runs at once; contacts, limiter stops and sonar hits; robot time; both
kinds of tracking error, each named."""

from __future__ import annotations

import argparse
import math
import struct
from pathlib import Path

import numpy as np
import pytest

from pioneer_bridge.commands import plot as plot_cmd
from pioneer_bridge.control.types import Mode
from pioneer_bridge.logs.channels import LogObstacle, SonarMount
from pioneer_bridge.logs.plot import (
    PlotError,
    draw_run,
    load_run,
    output_names,
    plot_run,
    runs_of,
    sonar_hits_mm,
)
from pioneer_bridge.logs.reader import HOST_TIME_LABEL, ROBOT_TIME_LABEL, load_truth_contacts
from pioneer_bridge.logs.writer import RunLog

from .logbuilders import CYCLE_NS, FRONT_RING, OBSTACLES, REFERENCE, T0_NS, cycle, write_run


def _png_size(path: Path) -> tuple[int, int]:
    data = path.read_bytes()
    assert data[:8] == b"\x89PNG\r\n\x1a\n" and data[12:16] == b"IHDR"
    width, height = struct.unpack(">II", data[16:24])
    return width, height


def _parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser()
    plot_cmd.add_parser(parser.add_subparsers())
    return parser


def test_plot_writes_a_png_of_the_expected_size(tmp_path: Path) -> None:
    log = write_run(tmp_path / "run.mcap", 60)
    out = plot_run(log, tmp_path / "fig.png", width_px=900, height_px=500)
    assert _png_size(out) == (900, 500)


def test_plot_command_default_size(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    log = write_run(tmp_path / "run.mcap", 30, robot_model="p2dx")
    args = _parser().parse_args(["plot", str(log), "-o", str(tmp_path / "fig.png")])
    assert plot_cmd.run(args) == 0
    assert _png_size(tmp_path / "fig.png") == (1600, 800)
    assert "fig.png" in capsys.readouterr().out
    missing = _parser().parse_args(["plot", str(tmp_path / "nope.mcap")])
    assert plot_cmd.run(missing) == 2
    assert "nope.mcap" in capsys.readouterr().err


def test_load_run_reads_cycles_reference_obstacles(tmp_path: Path) -> None:
    run = load_run(write_run(tmp_path / "run.mcap", 25, robot_model="p2dx"))
    assert run.cycles == tuple(cycle(i) for i in range(25)) and not run.recovered
    assert run.reference[0] == (0.0, 0.0, 0.0) and run.changes == ()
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
    c = cycle(0, x_mm=1000.0, y_mm=2000.0, th_deg=90.0, sonar_mm=(1000.0,))
    far = cycle(1, sonar_mm=(6000.0,))  # beyond the range: no hit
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


# -- every path of a run ------------------------------------------------------------------------

SECOND_PATH = [[4000.0, float(y), math.pi / 2] for y in range(0, 2001, 100)]
SECOND_WORLD = [LogObstacle("crate", False, circle_mm=(4100.0, 1000.0, 200.0))]


def _run_with_a_path_change(path: Path) -> Path:
    """40 cycles: 25 along the first path, then ``ctl path`` gives another world."""
    with RunLog(path, reference=REFERENCE, obstacles=OBSTACLES, sonar_poses=FRONT_RING) as log:
        for i in range(40):
            if i == 25:
                change_ns = T0_NS + i * CYCLE_NS - CYCLE_NS // 2
                log.write_reference(SECOND_PATH, change_ns)
                log.write_obstacles(SECOND_WORLD, change_ns)
            log.write_cycle(cycle(i), T0_NS + i * CYCLE_NS)
    return path


def test_every_path_of_a_run_is_drawn_with_its_span_and_obstacles(tmp_path: Path) -> None:
    run = load_run(_run_with_a_path_change(tmp_path / "run.mcap"))
    first, second = run.paths()
    assert (first.first, first.end, second.first, second.end) == (0, 25, 25, 40)
    assert [o.name for o in first.obstacles] == ["wall", "pillar"]
    assert (second.reference[0], [o.name for o in second.obstacles]) == (
        tuple(SECOND_PATH[0]), ["crate"])
    summary = draw_run(run, tmp_path / "fig.png")
    assert summary.marks["reference"] == 2
    assert summary.marks["path-change"] == 1 and summary.marks["path-change-time"] == 1
    assert "path 1 (0.0-2.4 s)" in summary.map_labels
    assert "path 2 (2.5-3.9 s)" in summary.map_labels
    assert "unforeseen obstacle, path 2" in summary.map_labels
    assert [f.path for f in summary.errors] == [0, 1]


def test_a_rotated_run_does_not_look_like_a_change_of_path(tmp_path: Path) -> None:
    with RunLog(tmp_path / "run.mcap", reference=REFERENCE, obstacles=OBSTACLES,
                max_age_s=1.0) as log:
        for i in range(35):
            log.write_cycle(cycle(i), T0_NS + i * CYCLE_NS)
        paths = log.paths
    assert len(paths) == 4
    (files,), notes = runs_of([tmp_path])
    assert files == list(paths) and notes == []
    run = load_run(files)
    assert len(run.cycles) == 35 and run.changes == ()


# -- several runs -------------------------------------------------------------------------------


def test_several_logs_and_folders_give_one_figure_per_run(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    from sim.truth import TruthLog, TruthSample

    logs = tmp_path / "logs"
    write_run(logs / "pioneer-20251212-090000.mcap", 20)
    write_run(logs / "pioneer-20251212-091500.mcap", 30)
    with TruthLog(logs / "truth.mcap") as truth:  # the emulator's, in the same folder
        truth.write(TruthSample(0.0, 0.0, 0.0, 0.0, False))
    out = tmp_path / "run.png"
    # The README's `plot logs/*.mcap -o run.png`, as the shell expands it, and the folder.
    for inputs in ([str(p) for p in sorted(logs.glob("*.mcap"))], [str(logs)]):
        code = plot_cmd.run(_parser().parse_args(["plot", *inputs, "-o", str(out)]))
        assert code == 0
        captured = capsys.readouterr()
        assert "truth.mcap: skipped, not a pioneer-bridge run log" in captured.err
        assert captured.out.splitlines() == [
            f"wrote {out} (from {logs / 'pioneer-20251212-090000.mcap'})",
            f"wrote {tmp_path / 'run-2.png'} (from {logs / 'pioneer-20251212-091500.mcap'})",
        ]
        assert _png_size(out) == _png_size(tmp_path / "run-2.png") == (1600, 800)
    runs, _ = runs_of([logs])
    assert output_names(runs, None) == [
        logs / "pioneer-20251212-090000.png",
        logs / "pioneer-20251212-091500.png",
    ]
    code = plot_cmd.run(_parser().parse_args(
        ["plot", str(logs), "--truth", str(logs / "truth.mcap")]))
    assert code == 2 and "belongs to one run" in capsys.readouterr().err


# -- what the figure marks ----------------------------------------------------------------------


def test_contacts_felt_and_true_contacts_are_marked(tmp_path: Path) -> None:
    from sim.truth import TruthLog, TruthSample

    with RunLog(tmp_path / "run.mcap", reference=REFERENCE, obstacles=OBSTACLES) as log:
        for i in range(30):
            felt = {"stall": 12 <= i < 15} | ({"bumper": "front"} if 20 <= i < 22 else {})
            log.write_cycle(cycle(i, **felt), T0_NS + i * CYCLE_NS)
    truth_path = tmp_path / "truth.mcap"
    with TruthLog(truth_path) as truth:
        for k in range(40):
            touching = 10 <= k < 13 or k == 30
            truth.write(TruthSample(k * 0.1, 10.0 * k, 5.0, 0.0, touching,
                                    "pillar" if touching else None))
    contacts = load_truth_contacts(truth_path)
    assert [(c.x_mm, c.obstacle) for c in contacts] == [(100.0, "pillar"), (300.0, "pillar")]
    summary = draw_run(tmp_path / "run.mcap", tmp_path / "fig.png", truth=contacts)
    assert summary.marks["contact"] == 2 and summary.marks["contact-time"] == 2
    assert summary.marks["true-contact"] == 2
    assert {"contact felt (stall/bumper)", "true contact (emulator)"} <= set(summary.map_labels)
    with pytest.raises(PlotError, match="not an emulator truth log"):
        load_truth_contacts(tmp_path / "run.mcap")


def test_limiter_stops_are_marked(tmp_path: Path) -> None:
    path = tmp_path / "run.mcap"
    with RunLog(path, reference=REFERENCE) as log:
        for i in range(30):
            limiter = "stopped" if i in (5, 6, 7, 18) else "none"
            log.write_cycle(cycle(i, limiter=limiter, cmd_vel_mm_s=0 if limiter == "stopped"
                                  else 300), T0_NS + i * CYCLE_NS)
    summary = draw_run(path, tmp_path / "fig.png")
    assert summary.marks["limiter-stop"] == 2 and summary.marks["limiter-time"] == 2
    assert "limiter stop" in summary.map_labels


def test_sonar_hits_stand_out_from_the_background(tmp_path: Path) -> None:
    summary = draw_run(write_run(tmp_path / "run.mcap", 30), tmp_path / "fig.png",
                       mounts=[SonarMount(*m) for m in FRONT_RING])
    assert summary.marks["sonar-hit"] == 30 * 7  # sonar 7 never has a reading
    # A lone hit on white: at least a third of the way to black in its darkest channel.
    assert summary.sonar_contrast >= 1 / 3


# -- time and errors ----------------------------------------------------------------------------


def test_the_time_axis_is_robot_time(tmp_path: Path) -> None:
    # The daemon against `pioneer-sim --speed 10`: t_s (host clock) runs a tenth of robot time.
    path = tmp_path / "run.mcap"
    with RunLog(path, reference=REFERENCE) as log:
        for i in range(50):
            log.write_cycle(cycle(i, t_s=i * 0.01), T0_NS + i * CYCLE_NS // 10)
    run = load_run(path)
    t, label = run.robot_time_s()
    assert label == ROBOT_TIME_LABEL
    np.testing.assert_allclose(t, np.arange(50) * 0.1)  # cycle x the SIP period
    summary = draw_run(run, tmp_path / "fig.png")
    assert summary.time_label == "robot time (s)"
    # A benchmark or a real robot: t_s agrees with the counter, and counts lost SIPs too.
    lost = load_run(write_run(tmp_path / "real.mcap", 30))
    np.testing.assert_allclose(lost.robot_time_s()[0], np.arange(30) * 0.1)
    # Over a lossy link (one SIP in three lost) the counter misses the lost SIPs; the daemon's
    # robot clock, where the records have it, counts them.
    lossy = tmp_path / "lossy.mcap"
    clock = [0.1 * (i + i // 2) for i in range(30)]
    with RunLog(lossy, reference=REFERENCE) as log:
        for i in range(30):
            log.write_cycle(cycle(i, t_s=clock[i] / 10, robot_t_s=clock[i]),
                            T0_NS + i * CYCLE_NS // 10)
    t, label = load_run(lossy).robot_time_s()
    assert label == ROBOT_TIME_LABEL
    np.testing.assert_allclose(t, clock)
    # A log without a cycle counter says that its axis may not be robot time.
    old = tmp_path / "old.mcap"
    with RunLog(old) as log:
        for i in range(5):
            log.write_cycle(cycle(i, cycle=0), T0_NS + i * CYCLE_NS)
    assert load_run(old).robot_time_s()[1] == HOST_TIME_LABEL


def test_the_error_panel_shows_the_whole_run_and_the_free_stretches(tmp_path: Path) -> None:
    # On the path, 2 mm off it, but 700 mm off while going round an unforeseen obstacle.
    pillar = LogObstacle("pillar", False, circle_mm=(5000.0, 100.0, 150.0))
    reference = [[float(x), 0.0, 0.0] for x in range(0, 10001, 50)]
    path = tmp_path / "run.mcap"
    with RunLog(path, reference=reference, obstacles=[pillar]) as log:
        for i in range(101):
            x = 100.0 * i
            near = abs(x - 5000.0) < 1000.0
            y = 700.0 * math.cos(math.pi * (x - 5000.0) / 2000.0) if near else 2.0
            log.write_cycle(cycle(i, x_mm=x, y_mm=y, mode=Mode.AVOID if near else Mode.TRACK),
                            T0_NS + i * CYCLE_NS)
    summary = draw_run(path, tmp_path / "fig.png")
    (figures,) = summary.errors
    assert figures.whole_max_mm == pytest.approx(700.0)
    assert figures.free_max_mm == pytest.approx(2.0) and figures.free_rms_mm == pytest.approx(2.0)
    assert 0 < figures.free_cycles < 101
    assert summary.marks["free-max"] == 2  # a line across the panel at the free-stretch max
    assert summary.marks["error"] == 101
