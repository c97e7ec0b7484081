"""Closest-point search (eqs 3-12): window, transforms, wrap, global start and re-search."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from pioneer_bridge.control.config import load_controller_config
from pioneer_bridge.control.search import ClosestPointSearch, to_robot_frame
from pioneer_bridge.control.trajectory import (
    circle_trajectory,
    from_arrays,
    line_trajectory,
    wrap_angle,
)

PAPER = load_controller_config("paper").search
DEFAULT = load_controller_config("default").search


def test_wrap_angle_range_and_values() -> None:
    assert wrap_angle(math.pi) == pytest.approx(math.pi)
    assert wrap_angle(-math.pi) == pytest.approx(math.pi)  # (-pi, pi]
    assert wrap_angle(3 * math.pi / 2) == pytest.approx(-math.pi / 2)
    assert wrap_angle(-7.0) == pytest.approx(-7.0 + 2 * math.pi)
    for a in np.linspace(-20, 20, 101):
        w = wrap_angle(float(a))
        assert -math.pi < w <= math.pi and math.isclose(math.cos(w), math.cos(a), abs_tol=1e-9)


def test_robot_frame_transform_eq9() -> None:
    # a point 1 m ahead of a robot facing +y is at RX = 1000, RY = 0
    assert to_robot_frame(0.0, 1000.0, math.pi / 2) == pytest.approx((1000.0, 0.0))
    # a point to the world's +x of a robot facing +y lies to its right
    rx, ry = to_robot_frame(1000.0, 0.0, math.pi / 2)
    assert rx == pytest.approx(0.0, abs=1e-9) and ry == pytest.approx(-1000.0)


def test_straight_line_outputs_and_window() -> None:
    t = line_trajectory((0.0, 0.0), (4000.0, 0.0), 20.0)
    s = ClosestPointSearch(t, PAPER)
    r = s.step(1000.0, 300.0, 0.0)  # left of the path, heading along it
    assert r.global_search == "start" and r.i_min == 50
    assert r.eta_min_mm == pytest.approx(300.0)
    assert math.degrees(r.phi_min_rad) == pytest.approx(-90.0)  # the path is to the right: N
    assert r.theta_a_rad == pytest.approx(0.0)
    assert (r.p_b, r.p_f, r.f) == (50 - PAPER.c1, 50 + PAPER.c2, 50 + PAPER.c3)
    r = s.step(1100.0, 300.0, math.radians(30))
    assert r.global_search is None and r.i_min == 55
    assert math.degrees(r.theta_a_rad) == pytest.approx(-30.0)


def test_phi_uses_atan2_and_keeps_the_half_plane() -> None:
    t = line_trajectory((0.0, 0.0), (4000.0, 0.0), 20.0)
    s = ClosestPointSearch(t, PAPER)
    r = s.step(1000.0, 300.0, math.pi)  # heading backwards: the path is to the robot's left
    assert math.degrees(r.phi_min_rad) == pytest.approx(90.0)
    assert math.degrees(r.theta_a_rad) == pytest.approx(180.0)  # wrapped into (-180, 180]


def test_the_window_limits_the_search_and_saturates_at_the_ends() -> None:
    t = line_trajectory((0.0, 0.0), (4000.0, 0.0), 20.0)
    s = ClosestPointSearch(t, PAPER)
    s.step(0.0, 0.0, 0.0)
    assert (s.p_b, s.p_f) == (0, PAPER.c2)
    r = s.step(3000.0, 0.0, 0.0)  # a jump of 3 m but within research_mm? no: 2.8 m away
    assert r.global_search == "re-search" and r.i_min == 150
    s2 = ClosestPointSearch(t, dataclasses.replace(PAPER, research_mm=1e9))
    s2.step(0.0, 0.0, 0.0)
    r = s2.step(3000.0, 0.0, 0.0)  # no re-search allowed: the window only slides by C2
    assert r.i_min == PAPER.c2 and r.global_search is None
    r = s2.step(4100.0, 0.0, 0.0)
    assert r.f <= t.n and r.p_f <= t.n


def test_never_backwards() -> None:
    t = line_trajectory((0.0, 0.0), (4000.0, 0.0), 20.0)
    s = ClosestPointSearch(t, PAPER)
    s.step(2000.0, 0.0, 0.0)
    pb = s.p_b
    assert pb is not None
    r = s.step(200.0, 1500.0, 0.0)  # far off and behind: re-search only forward of the window
    assert r.global_search == "re-search" and r.i_min >= pb and r.p_b >= pb


def test_circle_search_follows_the_robot_around() -> None:
    t = circle_trajectory((0.0, 2000.0), 2000.0, 20.0)
    s = ClosestPointSearch(t, PAPER)
    assert s.step(0.0, 0.0, 0.0).i_min == 0  # G_0 and G_N coincide: the start wins
    for k in range(1, 75):
        a = -math.pi / 2 + k * 0.08
        r = s.step(2100 * math.cos(a), 2000 + 2100 * math.sin(a), a + math.pi / 2)
        expected = round(k * 0.08 * 2000 / 20)
        assert abs(r.i_min - expected) <= 1
        assert r.eta_min_mm == pytest.approx(100.0, abs=1.0)
        assert math.degrees(r.phi_min_rad) == pytest.approx(
            90.0, abs=3.0
        )  # outside: path on the left


def _figure_eight() -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    # a lemniscate whose two lobes cross at the origin
    u = np.linspace(0.0, 2 * np.pi, 4000) + np.pi / 4  # start away from the crossing
    x = 2000 * np.sin(u)
    y = 1000 * np.sin(2 * u)
    s = np.concatenate([[0.0], np.cumsum(np.hypot(np.diff(x), np.diff(y)))])
    st = np.arange(0.0, s[-1], 20.0)
    xs, ys = np.interp(st, s, x), np.interp(st, s, y)
    a = np.unwrap(np.arctan2(np.gradient(ys), np.gradient(xs)))
    return xs, ys, a


def test_figure_eight_window_does_not_jump_lobes_at_the_crossing() -> None:
    xs, ys, a = _figure_eight()
    t = from_arrays(xs, ys, a, 20.0, max_turn_deg=20.0)
    s = ClosestPointSearch(t, DEFAULT)
    previous = -1
    crossings = 0
    for i in range(0, t.n - 5, 5):
        x, y, al = t.point(i)
        r = s.step(x + 30 * math.cos(al + math.pi / 2), y + 30 * math.sin(al + math.pi / 2), al)
        assert abs(r.i_min - i) <= 2, (i, r.i_min)  # the other lobe passes near the crossing
        assert r.i_min >= previous - PAPER.c1
        previous = r.i_min
        crossings += abs(x) < 100 and 0 < i < t.n - 50
    assert crossings > 0


def test_refine_gives_the_distance_to_the_path_not_to_the_sample() -> None:
    t = line_trajectory((0.0, 0.0), (4000.0, 0.0), 100.0)
    coarse = ClosestPointSearch(t, PAPER).step(1050.0, 10.0, 0.0)
    fine = ClosestPointSearch(t, DEFAULT).step(1050.0, 10.0, 0.0)
    assert coarse.eta_min_mm == pytest.approx(math.hypot(50, 10))
    assert fine.eta_min_mm == pytest.approx(10.0)
    assert math.degrees(fine.phi_min_rad) == pytest.approx(-90.0)


def test_phi_continuous_when_facing_away_from_the_path() -> None:
    t = line_trajectory((0.0, 0.0), (4000.0, 0.0), 20.0)
    # left of the path, heading 100 deg (away): the target is behind, slightly left
    plain = ClosestPointSearch(t, PAPER).step(1000.0, 500.0, math.radians(100))
    cont = ClosestPointSearch(t, DEFAULT).step(1000.0, 500.0, math.radians(100))
    assert math.degrees(plain.phi_min_rad) == pytest.approx(170.0)
    assert math.degrees(cont.phi_min_rad) == pytest.approx(-190.0)  # theta_a - 90: still "right"
