"""Full runs of the daemon against the emulator, both as processes, over TCP and a pty."""

from __future__ import annotations

import contextlib
import signal
import time
from pathlib import Path

import pytest
from hil_helpers import (
    CONTROLLER,
    circle_world,
    line_world,
    only_log,
    read_cycles,
    read_truth,
    start_daemon,
    truth_stopped_at_end,
    wait_for,
)

from pioneer_bridge.ctlsocket import Request, request

pytestmark = pytest.mark.hil


def _contacts(truth: list[dict[str, object]]) -> list[object]:
    return [s["contact_obstacle"] for s in truth if s["contact"]]


def _run_until_done(tmp_path: Path, daemons: list, world: Path, url: str, *extra: str) -> int:
    daemon = start_daemon(["--connect", url, "--world", str(world), "--log-dir",
                           str(tmp_path / "logs"), "--until-done", "--controller",
                           CONTROLLER, *extra], tmp_path)
    daemons.append(daemon)
    try:
        code = daemon.wait(60)
    finally:
        logs = sorted((tmp_path / "logs").glob("*.mcap"))
        if logs:  # on a failure, show where the robot was
            with contextlib.suppress(Exception):
                for c in read_cycles(logs[0])[-3:]:
                    print({k: c[k] for k in ("t_s", "x_mm", "y_mm", "th_deg", "mode", "i_min")})
    assert code == 0, daemon.stderr_path.read_text()[-3000:]
    return code


def test_straight_path_with_an_obstacle_over_tcp(tmp_path: Path, sim_factory, daemons) -> None:
    world = line_world(tmp_path)
    sim, truth_path = sim_factory(world)
    _run_until_done(tmp_path, daemons, world, sim.url)
    sim.stop()
    truth = read_truth(truth_path)
    assert truth, "the emulator wrote no truth log"
    assert _contacts(truth) == []
    end = truth[-1]
    assert end["x_mm"] == pytest.approx(4000.0, abs=250.0)  # at G_N, the path's end
    assert end["y_mm"] == pytest.approx(0.0, abs=250.0)
    cycles = read_cycles(only_log(tmp_path / "logs"))
    modes = {c["mode"] for c in cycles}
    assert "avoid" in modes, "the box on the line was never avoided"
    assert cycles[-1]["mode"] == "done"
    assert all(c["cycle_latency_ms"] is not None for c in cycles)


def test_circular_path_with_an_obstacle_over_a_pty(tmp_path: Path, sim_factory, daemons) -> None:
    world = circle_world(tmp_path)
    sim, truth_path = sim_factory(world, pty=True)
    assert sim.url.startswith("/dev/")
    _run_until_done(tmp_path, daemons, world, sim.url)
    sim.stop()
    truth = read_truth(truth_path)
    assert _contacts(truth) == []
    # Three quarters of the circle: G_N is its westmost point.
    assert truth[-1]["x_mm"] == pytest.approx(-1200.0, abs=250.0)
    assert truth[-1]["y_mm"] == pytest.approx(1200.0, abs=250.0)
    cycles = read_cycles(only_log(tmp_path / "logs"))
    assert "avoid" in {c["mode"] for c in cycles}


def test_sigterm_mid_run_stops_the_robot_and_leaves_a_readable_log(
        tmp_path: Path, sim_factory, daemons) -> None:
    world = line_world(tmp_path, length_mm=20000.0, obstacle_at_mm=15000.0)
    sim, truth_path = sim_factory(world)
    logs = tmp_path / "logs"
    sock = tmp_path / "ctl.sock"
    daemon = start_daemon(["--connect", sim.url, "--world", str(world), "--log-dir", str(logs),
                           "--controller", CONTROLLER, "--socket", str(sock)], tmp_path)
    daemons.append(daemon)

    def driving() -> bool:
        try:
            status = request(sock, Request("status"))
        except OSError:
            return False
        return bool(status.get("pose")) and status["pose"]["x_mm"] > 300.0

    wait_for(driving, 30, "the robot to drive 300 mm")
    daemon.proc.send_signal(signal.SIGTERM)
    assert daemon.wait(10) == 0
    time.sleep(0.5)  # let the emulator's clock run on (5 s of robot time) with the robot idle
    sim.stop()
    truth = read_truth(truth_path)
    assert truth, f"no truth log: {sim.stderr_path.read_text()[-2000:]}"
    assert truth_stopped_at_end(truth), truth[-5:]
    assert truth[-1]["x_mm"] > 300.0
    cycles = read_cycles(only_log(logs))  # a finished MCAP (footer) that the reader accepts
    assert cycles and cycles[-1]["x_mm"] > 0.0
    texts = daemon.event_texts()
    assert any('"shutdown requested"' in t for t in texts)
    latency = [e for e in daemon.events() if e.get("event") == "cycle latency"]
    assert latency and latency[0]["p99_ms"] >= latency[0]["p50_ms"] > 0



CLOSED_PASSAGE = """\
[robot]
model = "p2de"
start = [0.0, 0.0, 0.0]

[path]
kind = "line"
from = [0.0, 0.0]
to = [6000.0, 0.0]
spacing_mm = 20.0

# Two unforeseen boxes either side of the path leave 40 mm beside the 425 mm body: closed to
# a robot that keeps 100 mm from everything. The way on is round the outside of either, a
# metre out: too far for the avoidance to find by itself while the tracking pulls it back to
# the line (with boxes 300 mm wide it sometimes did, and no detour was needed).
[[obstacles]]
name = "passage-left"
kind = "box"
min = [2800.0, 252.5]
max = [3200.0, 1252.5]
known = false

[[obstacles]]
name = "passage-right"
kind = "box"
min = [2800.0, -1252.5]
max = [3200.0, -252.5]
known = false
"""


def test_a_closed_passage_is_gone_round_by_a_detour(tmp_path: Path, sim_factory,
                                                    daemons) -> None:
    world = tmp_path / "closed.toml"
    world.write_text(CLOSED_PASSAGE)
    sim, truth_path = sim_factory(world)
    _run_until_done(tmp_path, daemons, world, sim.url)
    sim.stop()
    truth = read_truth(truth_path)
    assert _contacts(truth) == []
    assert truth[-1]["x_mm"] == pytest.approx(6000.0, abs=250.0)
    assert truth[-1]["y_mm"] == pytest.approx(0.0, abs=250.0)
    # It went round, not through: beside the boxes the body's centre was out wide.
    beside = [s for s in truth if 2800.0 <= float(s["x_mm"]) <= 3200.0]  # type: ignore[arg-type]
    assert beside and min(abs(float(s["y_mm"])) for s in beside) > 1252.5  # type: ignore[arg-type]
    cycles = read_cycles(only_log(tmp_path / "logs"))
    detours = [c["detour"] for c in cycles if c.get("detour")]
    assert any(str(d).startswith("blocked on the path: detour of") for d in detours), detours
    assert cycles[-1]["mode"] == "done"
