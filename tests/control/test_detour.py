"""A detour off a blocked reference: around the sensed points, back on the path beyond them."""

from __future__ import annotations

import numpy as np
import pytest

from pioneer_bridge.control.config import load_controller_config
from pioneer_bridge.control.detour import (
    Detour,
    DetourSettings,
    detour_planner,
    plan_detour,
    point_radius_mm,
)
from pioneer_bridge.control.trajectory import line_trajectory
from sim.geometry import Box, distance_to_shape

CONFIG = load_controller_config("default")
REFERENCE = line_trajectory((0.0, 0.0), (6000.0, 0.0), 20.0)


def _passage_points(room_mm: float) -> np.ndarray:
    """What a sonar memory holds of a passage at x 2800-3200 leaving ``room_mm`` beside a
    P2-DE's 425 mm body on each side: its two faces toward the path, every 25 mm."""
    half_gap = 212.5 + room_mm
    xs = np.arange(2800.0, 3201.0, 25.0)
    return np.concatenate([np.column_stack((xs, np.full_like(xs, side * half_gap)))
                           for side in (1.0, -1.0)])


def _clearance(detour: Detour, points: np.ndarray) -> np.ndarray:
    """Each sample's distance from the nearest point."""
    t = detour.trajectory
    return np.min(np.hypot(t.x_mm[:, None] - points[:, 0], t.y_mm[:, None] - points[:, 1]),
                  axis=1)


def test_a_detour_goes_round_a_closed_passage_and_rejoins_the_path_beyond_it() -> None:
    points = _passage_points(40.0)            # 40 mm a side: closed with a 100 mm margin
    start = (2300.0, 0.0)
    found = plan_detour(REFERENCE, 115, start, points, (), CONFIG, "p2de")
    assert isinstance(found, Detour), found
    t = found.trajectory
    assert (t.x_mm[0], t.y_mm[0]) == pytest.approx(start)
    assert (t.x_mm[-1], t.y_mm[-1]) == pytest.approx((6000.0, 0.0))   # the path's own end
    # It does not go through the passage: beside the obstacle's x extent it is out wide, at
    # least the planner's minimum inflation (robot radius 250 + margin 100) plus the points'
    # own radius from every point, less half a cell.
    beside = (t.x_mm > 2750.0) & (t.x_mm < 3250.0)
    assert beside.any() and np.all(np.abs(t.y_mm[beside]) > 252.5 + 300.0)
    far = np.hypot(t.x_mm - start[0], t.y_mm - start[1]) > DetourSettings().free_start_mm
    assert _clearance(found, points)[far].min() >= 250.0 + 100.0 + 50.0 - 25.0 * np.sqrt(2.0)
    # Back on the reference past the rejoin point and the fillet that rounds the corner
    # there (trajectory.fillet_mm, 300 mm): every sample lies on y = 0.
    rejoin_x = REFERENCE.x_mm[found.rejoin_index]
    assert rejoin_x > 3200.0
    after = t.x_mm > rejoin_x + CONFIG.trajectory.fillet_mm
    assert after.sum() > 50 and np.abs(t.y_mm[after]).max() < 1.0
    assert found.sensed_points == len({(int(x // 50), int(y // 50)) for x, y in points})


def test_the_rejoin_point_is_clear_of_what_was_sensed() -> None:
    points = _passage_points(40.0)
    found = plan_detour(REFERENCE, 115, (2300.0, 0.0), points, (), CONFIG, "p2de")
    assert isinstance(found, Detour)
    x = REFERENCE.x_mm[found.rejoin_index]
    s = DetourSettings()
    need = 250.0 + CONFIG.planner.margin_mm + s.point_radius_mm + s.rejoin_clear_mm
    assert np.hypot(points[:, 0] - x, points[:, 1]).min() > need
    assert x >= 2300.0 + s.rejoin_after_mm - 20.0


def test_the_rejoin_point_is_clear_of_the_known_obstacles_too() -> None:
    # A known box 300 mm beside the path just past the passage, nearer than the planner's
    # minimum inflation (robot radius 250 + margin 100), where the first sample clear of the
    # sensed points lies: the planner refuses a goal there, so the rejoin point is past it.
    box = Box(3600.0, 300.0, 4200.0, 700.0)
    found = plan_detour(REFERENCE, 115, (2300.0, 0.0), _passage_points(40.0), (box,), CONFIG,
                        "p2de")
    assert isinstance(found, Detour), found
    x = REFERENCE.x_mm[found.rejoin_index]
    inflation = 250.0 + CONFIG.planner.margin_mm
    assert x > 4200.0 and distance_to_shape(box, x, 0.0) > inflation + CONFIG.planner.cell_mm
    assert distance_to_shape(box, x - 20.0, 0.0) <= inflation + CONFIG.planner.cell_mm
    without = plan_detour(REFERENCE, 115, (2300.0, 0.0), _passage_points(40.0), (), CONFIG,
                          "p2de")
    assert isinstance(without, Detour) and REFERENCE.x_mm[without.rejoin_index] < 4200.0


def test_no_detour_out_of_a_closed_room_says_why() -> None:
    # The path runs down a known room 1.1 m wide; the passage closes it in the middle.
    walls = (Box(-600.0, 550.0, 6600.0, 650.0), Box(-600.0, -650.0, 6600.0, -550.0),
             Box(-600.0, -650.0, -500.0, 650.0), Box(6500.0, -650.0, 6600.0, 650.0))
    found = plan_detour(REFERENCE, 115, (2300.0, 0.0), _passage_points(40.0), walls, CONFIG,
                        "p2de")
    assert isinstance(found, str)
    assert "no path" in found


def test_points_out_of_reach_are_left_out() -> None:
    points = _passage_points(40.0)
    found = plan_detour(REFERENCE, 115, (2300.0, 0.0), points, (), CONFIG, "p2de",
                        DetourSettings(reach_mm=100.0))
    # Nothing within reach: the plan is the reference itself, straight on to the rejoin point.
    assert isinstance(found, Detour)
    assert found.sensed_points == 0
    assert np.abs(found.trajectory.y_mm).max() < 1.0


def test_the_replanner_hands_the_cycle_a_navigator_on_the_detour() -> None:
    made: list[object] = []

    def make(trajectory: object) -> object:
        made.append(trajectory)
        return ("navigator", trajectory)

    replan = detour_planner((), CONFIG, "p2de", make)

    class Pose:
        x_mm, y_mm, th_rad = 2300.0, 0.0, 0.0

    found = replan(REFERENCE, Pose(), 115, _passage_points(40.0), 100.0)
    assert not isinstance(found, str)
    navigator, detour = found
    assert navigator == ("navigator", detour.trajectory) and made == [detour.trajectory]


def test_at_the_default_margin_the_points_keep_their_own_radius() -> None:
    # Half the body (212.5) + the margin (100) + the slack (50) is within the planner's
    # inflation (250 + 100) and the points' 50 mm: nothing changes at the default margin.
    assert point_radius_mm("p2de", CONFIG, 100.0) == DetourSettings().point_radius_mm
    assert point_radius_mm("p2de", CONFIG, 0.0) == DetourSettings().point_radius_mm


def _body_clearance_past_the_start(detour: Detour, points: np.ndarray) -> float:
    """The least distance from the body's side to a point, past the free start."""
    t = detour.trajectory
    far = np.hypot(t.x_mm - t.x_mm[0], t.y_mm - t.y_mm[0]) > DetourSettings().free_start_mm
    return float(_clearance(detour, points)[far].min()) - 212.5


def test_a_wider_margin_is_kept_along_the_detour() -> None:
    # With a 250 mm margin a detour at the default inflation passes the points 400 mm from
    # the centre line, 187.5 mm from the body's side: the envelope would stop the robot on
    # it. The points grow so that the body keeps the margin and the slack.
    points = _passage_points(40.0)
    keep = 250.0
    assert point_radius_mm("p2de", CONFIG, keep) == pytest.approx(212.5 + 250.0 + 50.0 - 350.0)
    wide = plan_detour(REFERENCE, 115, (2300.0, 0.0), points, (), CONFIG, "p2de", keep_mm=keep)
    narrow = plan_detour(REFERENCE, 115, (2300.0, 0.0), points, (), CONFIG, "p2de")
    assert isinstance(wide, Detour) and isinstance(narrow, Detour)
    assert _body_clearance_past_the_start(wide, points) >= keep + 50.0 - 25.0 * np.sqrt(2.0)
    assert _body_clearance_past_the_start(narrow, points) < keep
