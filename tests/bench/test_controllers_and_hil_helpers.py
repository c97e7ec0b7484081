"""The baseline's sonar stop, the controller registry, and the --hil log readers' pure parts."""

from __future__ import annotations

import math

import pytest

from pioneer_bridge.bench.controllers import make_navigator, parse_controllers
from pioneer_bridge.bench.hil import emulator_slipped_s, trace_from_cycles, truth_contacts
from pioneer_bridge.bench.jobs import JobResult
from pioneer_bridge.bench.purepursuit import PurePursuit, SonarMountXY
from pioneer_bridge.bench.report import slip_line
from pioneer_bridge.control.navigator import Navigator
from pioneer_bridge.control.trajectory import Trajectory, line_trajectory
from pioneer_bridge.control.types import NavInput


def _line() -> Trajectory:
    return line_trajectory((0.0, 0.0), (5000.0, 0.0), 20.0)


def Pose(x_mm: float, y_mm: float, th_rad: float, sonar: list[float | None]) -> NavInput:  # noqa: N802
    return NavInput(x_mm, y_mm, th_rad, sonar)


FRONT = [SonarMountXY(166.0, 27.0, math.radians(10.0)), SonarMountXY(69.0, 136.0, math.pi / 2)]


def test_pure_pursuit_stops_for_an_echo_in_its_corridor_only() -> None:
    pp = PurePursuit(FRONT, _line())
    clear = pp.step(Pose(0.0, 0.0, 0.0, [None, None]))
    assert clear.mode == "track" and clear.v_mm_s > 0
    ahead = pp.step(Pose(10.0, 0.0, 0.0, [300.0, None]))  # echo ~460 mm ahead, on the axis
    assert ahead.mode == "stop" and ahead.v_mm_s == 0 and ahead.w_deg_s == 0
    beside = pp.step(Pose(20.0, 0.0, 0.0, [None, 300.0]))  # echo to the left: not in the way
    assert beside.mode == "track"


def test_pure_pursuit_steers_back_to_the_path_and_finishes() -> None:
    pp = PurePursuit(FRONT, _line())
    left_of_path = pp.step(Pose(0.0, 200.0, 0.0, [None, None]))
    assert left_of_path.w_deg_s < 0  # turn right, towards the path
    done = pp.step(Pose(4990.0, 0.0, 0.0, [None, None]))
    assert done.mode in ("track", "done")


def test_controller_names_are_checked() -> None:
    assert parse_controllers("default, pure-pursuit") == ["default", "pure-pursuit"]
    with pytest.raises(ValueError, match="unknown controller 'nope'"):
        parse_controllers("default,nope")
    with pytest.raises(ValueError, match="known: default, paper, pure-pursuit"):
        make_navigator("nope", _line())
    with pytest.raises(ValueError, match="renamed: use 'paper'"):
        parse_controllers("fuzzy-paper")
    paper = make_navigator("paper", _line())
    assert isinstance(paper, Navigator) and paper.config.name == "paper"


def test_hil_trace_uses_sip_count_as_simulated_time() -> None:
    cycles = [
        {"x_mm": 1.0 * k, "y_mm": 0.0, "th_deg": 90.0, "v_mm_s": 10.0, "mode": "track"}
        for k in range(5)
    ]
    trace = trace_from_cycles(cycles)
    assert trace.t_s.tolist() == pytest.approx([0.0, 0.1, 0.2, 0.3, 0.4])
    assert trace.th_rad[0] == pytest.approx(math.pi / 2)


def test_truth_contacts_count_onsets_per_obstacle() -> None:
    samples = [
        {"contact": False, "contact_obstacle": None},
        {"contact": True, "contact_obstacle": 2},
        {"contact": True, "contact_obstacle": 2},
        {"contact": False, "contact_obstacle": None},
        {"contact": True, "contact_obstacle": 2},
        {"contact": True, "contact_obstacle": 0},
    ]
    assert truth_contacts(samples) == 3


def test_the_emulators_slip_is_read_from_its_last_disconnect_line() -> None:
    log = ("event='client disconnected' t_s=9.1 time_slips=2 time_slipped_s=0.25\n"
           "event='client disconnected' t_s=20.4 time_slips=5 time_slipped_s=1.5\n")
    assert emulator_slipped_s(log) == 1.5
    assert emulator_slipped_s("event='listening' port=8101\n") is None


def test_the_slip_line_counts_the_runs_whose_emulator_fell_behind() -> None:
    def run(slipped: float | None) -> JobResult:
        return JobResult(0, {}, None, "", 0, 0.0, 0, None, None, emulator_slipped_s=slipped)

    assert slip_line([run(None), run(0.0)]) is None
    line = slip_line([run(0.0), run(0.5), run(1.25), run(None)])
    assert line is not None
    assert line.startswith("the emulator's clock slipped in 2 of 4 runs, 1.75 s of robot time "
                           "in all, at most 1.25 s in one")
