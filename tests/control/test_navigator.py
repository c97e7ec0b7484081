"""The navigator in closed loop with a kinematic unicycle (not the emulator), and its API."""

from __future__ import annotations

import math

import numpy as np
import pytest

from pioneer_bridge.control import (
    ControllerConfig,
    Navigator,
    NavInput,
    circle_trajectory,
    line_trajectory,
    load_controller_config,
    step_many,
)
from pioneer_bridge.control.navigator import group_indices
from pioneer_bridge.control.types import Stop, StopReason

from .unicycle import Box, body_hits_box, run, sonar_ranges

DEFAULT = load_controller_config("default")
PAPER = load_controller_config("paper")


def test_groups_by_bearing_from_protocol_robots() -> None:
    assert group_indices("p2dx", DEFAULT.groups) == ((5, 6, 7), (2, 3, 4, 5), (0, 1, 2))


@pytest.mark.parametrize("config", [DEFAULT, PAPER], ids=["default", "paper"])
def test_converges_from_500_mm_off_and_45_deg_within_3_m(config: ControllerConfig) -> None:
    traj = line_trajectory((0.0, 0.0), (6000.0, 0.0), 20.0)
    rec = run(Navigator(config, traj), (0.0, 500.0, math.radians(-45.0)), 400)
    beyond = [abs(y) for x, y, _ in rec.poses if x >= 3000.0]
    assert beyond and max(beyond) < 20.0
    assert rec.outputs[-1].mode == "done"


def test_circle_of_2_m_under_30_mm_rms_after_convergence() -> None:
    traj = circle_trajectory((0.0, 2000.0), 2000.0, 20.0)
    rec = run(Navigator(DEFAULT, traj), (0.0, -300.0, math.radians(20.0)), 900)
    e = np.array([abs(math.hypot(x, y - 2000.0) - 2000.0) for x, y, _ in rec.poses])
    first = int(np.nonzero(e < 50.0)[0][0])
    assert math.sqrt(float(np.mean(e[first:] ** 2))) < 30.0
    assert rec.outputs[-1].mode == "done"


def test_box_on_a_straight_path_is_passed_without_contact_and_rejoined() -> None:
    traj = line_trajectory((0.0, 0.0), (8000.0, 0.0), 20.0)
    box = Box(2500.0, -200.0, 2900.0, 200.0)
    rec = run(Navigator(DEFAULT, traj), (0.0, 0.0, 0.0), 700, [box])
    assert rec.contacts == 0
    modes = [o.mode for o in rec.outputs]
    assert "avoid" in modes and modes[-1] == "done"
    last = max(i for i, m in enumerate(modes) if m == "avoid")
    assert rec.poses[last][0] > box.x0  # the last avoidance ends beside or past the box
    travelled = 0.0
    for k in range(last + 1, len(rec.poses)):
        (x0, y0, _), (x1, y1, _) = rec.poses[k - 1], rec.poses[k]
        travelled += math.hypot(x1 - x0, y1 - y0)
        if abs(y1) < 50.0:
            break
    assert travelled <= 1500.0  # rejoin distance (docs/benchmark.md)
    free = [y for x, y, _ in rec.poses if x < 1000.0 or x > 2900.0 + 1500.0]
    assert math.sqrt(sum(y * y for y in free) / len(free)) <= 25.0
    switches = rec.outputs[-1].switches
    assert 2 <= switches <= 20 and switches % 2 == 0


def test_unicycle_helpers_see_and_touch_the_box() -> None:
    box = Box(1000.0, -200.0, 1400.0, 200.0)
    r = sonar_ranges(0.0, 0.0, 0.0, [box])
    assert r[3] == pytest.approx(1000.0 - 166.0, abs=1.0) and r[0] is None
    assert body_hits_box(800.0, 0.0, 0.0, box) and not body_hits_box(780.0, 0.0, 0.0, box)


def test_missing_sonar_readings_count_as_far() -> None:
    traj = line_trajectory((0.0, 0.0), (3000.0, 0.0), 20.0)
    a = Navigator(DEFAULT, traj).step(NavInput(0.0, 0.0, 0.0, [None] * 8))
    b = Navigator(DEFAULT, traj).step(NavInput(0.0, 0.0, 0.0, None))
    assert a == b and a.mode == "track" and a.groups_mm == (5000.0,) * 3


def test_output_fields_and_avoid_switch() -> None:
    traj = line_trajectory((0.0, 0.0), (3000.0, 0.0), 20.0)
    nav = Navigator(DEFAULT, traj)
    out = nav.step(NavInput(100.0, 200.0, 0.0, [None, None, None, 300.0, None, None, None, None]))
    assert out.mode == "avoid" and out.switch_reason == "front 300 mm <= 350 mm"
    assert out.i_min == 5 and out.eta_min_mm == pytest.approx(200.0)
    assert out.phi_min_deg == pytest.approx(-90.0) and out.theta_a_deg == pytest.approx(0.0)
    assert out.v_mm_s < 100.0 and out.w_deg_s > 0.0  # front near: slow, turn to the open side
    assert out.global_search == "start"


def test_readings_the_known_map_explains_do_not_switch_default_but_switch_paper() -> None:
    # The front sonar reads 300 mm, an echo from an obstacle on the planner's map: `default`
    # ([supervisor] known_map) keeps tracking; `paper` avoids. Both report what the sonar saw
    # (the avoidance controller's inputs).
    traj = line_trajectory((0.0, 0.0), (3000.0, 0.0), 20.0)
    sonar = [None, None, None, 300.0, None, None, None, None]
    explained = [False, False, False, True, False, False, False, False]
    assert DEFAULT.supervisor.known_map and not PAPER.supervisor.known_map
    out = Navigator(DEFAULT, traj).step(NavInput(0.0, 0.0, 0.0, sonar,
                                                 sonar_explained=explained))
    assert out.mode == "track" and out.groups_mm == (5000.0, 300.0, 5000.0)
    paper = Navigator(PAPER, traj).step(NavInput(0.0, 0.0, 0.0, sonar,
                                                 sonar_explained=explained))
    assert paper.mode == "avoid" and paper.groups_mm is not None
    assert paper.groups_mm[1] == 300.0
    # Not explained: default avoids as before.
    unknown = Navigator(DEFAULT, traj).step(NavInput(0.0, 0.0, 0.0, sonar,
                                                     sonar_explained=[False] * 8))
    assert unknown.mode == "avoid"


def test_stop_when_no_rule_fired() -> None:
    traj = line_trajectory((0.0, 0.0), (3000.0, 0.0), 20.0)
    nav = Navigator(DEFAULT, traj)
    result, groups = nav.prepare(NavInput(0.0, 0.0, 0.0))
    out = nav.finish(
        NavInput(0.0, 0.0, 0.0), result, groups, (100.0, 1.0), (50.0, 1.0), (False, True)
    )
    assert out.mode == "stop" and out.stop == Stop(StopReason.NO_RULE, "in track")
    assert out.v_mm_s == 0.0 and out.w_deg_s == 0.0


def test_done_only_at_the_end_and_past_g_n() -> None:
    traj = line_trajectory((0.0, 0.0), (1000.0, 0.0), 20.0)
    nav = Navigator(DEFAULT, traj)
    for x in range(0, 1000, 100):  # before G_N, even within 200 mm of it
        assert nav.step(NavInput(float(x), 0.0, 0.0)).mode == "track"
    assert nav.step(NavInput(1010.0, 50.0, 0.0)).mode == "done"
    assert nav.step(NavInput(0.0, 0.0, 0.0)).mode == "done"  # latched


def test_closed_circle_is_not_done_at_the_start() -> None:
    traj = circle_trajectory((0.0, 2000.0), 2000.0, 20.0)
    out = Navigator(DEFAULT, traj).step(NavInput(10.0, 0.0, 0.0))
    assert out.mode == "track" and out.i_min == 0


def test_step_many_equals_step() -> None:
    traj = line_trajectory((0.0, 0.0), (3000.0, 0.0), 20.0)
    poses = [(0.0, 300.0 * k, 0.1 * k) for k in range(5)]
    sonar = [None, None, 900.0, 400.0, None, 320.0, None, None]
    single = [Navigator(DEFAULT, traj).step(NavInput(*p, sonar)) for p in poses]
    navs = [Navigator(DEFAULT, traj) for _ in poses]
    batch = step_many(navs, [NavInput(*p, sonar) for p in poses])
    for a, b in zip(single, batch, strict=True):
        assert a.mode == b.mode and a.v_mm_s == pytest.approx(b.v_mm_s)
        assert a.w_deg_s == pytest.approx(b.w_deg_s)


def test_a_non_finite_pose_stops_without_touching_the_search() -> None:
    traj = line_trajectory((0.0, 0.0), (3000.0, 0.0), 20.0)
    nav = Navigator(DEFAULT, traj)
    out = nav.step(NavInput(math.nan, 0.0, 0.0))
    assert out.mode == "stop" and out.stop == Stop(StopReason.POSE_INVALID) and out.v_mm_s == 0.0
    assert nav.step(NavInput(0.0, 0.0, 0.0)).global_search == "start"
    outs = step_many(
        [nav, Navigator(DEFAULT, traj)], [NavInput(0.0, 0.0, math.inf), NavInput(0.0, 0.0, 0.0)]
    )
    assert [o.mode for o in outs] == ["stop", "track"]


def test_bad_sonar_values_are_ignored() -> None:
    traj = line_trajectory((0.0, 0.0), (3000.0, 0.0), 20.0)
    out = Navigator(DEFAULT, traj).step(NavInput(0.0, 0.0, 0.0, [math.nan, -5.0, 9000.0]))
    assert out.groups_mm == (5000.0, 5000.0, 5000.0) and out.mode == "track"


def test_side_room_is_the_lateral_room_beside_the_body() -> None:
    from pioneer_bridge.control.navigator import side_room_mm, side_sonars

    sides = side_sonars("p2de")
    assert [i for i, _, _ in sides] == [0, 1, 6, 7]  # +-90 and +-50 deg
    far = [5000.0] * 8
    assert side_room_mm(far, sides, 212.5)[0] > 3000.0  # nothing near on either side
    ranges = list(far)
    ranges[0], ranges[7] = 100.0, 250.0  # the 90 deg sonars sit 136 mm off the axis
    right, left = side_room_mm(ranges, sides, 212.5)
    assert left == pytest.approx(136.0 + 100.0 - 212.5)
    assert right == pytest.approx(136.0 + 250.0 - 212.5)


def test_in_a_passage_the_robot_aligns_with_the_path_and_moves_to_the_middle() -> None:
    from pioneer_bridge.control.navigator import PASSAGE_TURN_MAX_DEG_S, passage_turn_deg_s

    # Aligned and centred: straight on. 60 mm more room on the left: 0.2 deg/s per mm of the
    # 30 mm off the middle, to the left. Misaligned by 5 deg to the right of the path: 5 deg/s
    # back. Never faster than the cap.
    assert passage_turn_deg_s(0.0, (150.0, 150.0), 0.2) == 0.0
    assert passage_turn_deg_s(0.0, (120.0, 180.0), 0.2) == pytest.approx(6.0)
    assert passage_turn_deg_s(math.radians(5.0), (150.0, 150.0), 0.2) == pytest.approx(5.0)
    assert passage_turn_deg_s(0.0, (0.0, 1000.0), 0.2) == PASSAGE_TURN_MAX_DEG_S
    assert passage_turn_deg_s(0.0, (math.inf, 100.0), 0.2) == 0.0  # one side unseen: align only


def test_default_centres_in_a_passage_and_paper_does_not() -> None:
    # Obstacles beside the body, 171 mm of room on the left and 250 mm on the right, the way
    # ahead free, the robot on the path and aligned: `default` turns toward the roomier right
    # side; `paper` avoids (its rules turn from the nearer obstacle).
    traj = line_trajectory((0.0, 0.0), (3000.0, 0.0), 20.0)
    sonar = [248.0, 380.0, 5000.0, 5000.0, 5000.0, 5000.0, 600.0, 326.0]
    out = Navigator(DEFAULT, traj).step(NavInput(0.0, 0.0, 0.0, sonar))
    assert out.mode == "track" and out.w_deg_s < 0.0
    paper = Navigator(PAPER, traj).step(NavInput(0.0, 0.0, 0.0, sonar))
    assert paper.mode == "avoid"
