"""Sonar memory: projection, merging, seen-through clearing, decay by time, travel and count."""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import pytest

from pioneer_bridge.envelope import EnvelopeConfig, Pose, SonarMemory
from protocol import robot_params

P2DE = robot_params("p2de")
ORIGIN = Pose(0.0, 0.0, 0.0)


def _memory(**settings: Any) -> SonarMemory:
    """A memory that places each echo on its axis only (``beam_deg`` 0) and at the range read
    (``range_error_mm`` 0), unless told: the rules below are about single points; the arc
    across the beam and the range error have their own tests."""
    settings.setdefault("beam_deg", 0.0)
    settings.setdefault("range_error_mm", 0.0)
    return SonarMemory(P2DE.sonar_poses, EnvelopeConfig(**settings), max_range_mm=5000.0)


def _hit(index: int, range_mm: float, pose: Pose = ORIGIN) -> tuple[float, float]:
    """Where sonar ``index`` (docs/p2os.md §6.2) sees an echo at ``range_mm`` from ``pose``."""
    m = P2DE.sonar_poses[index]
    c, s = math.cos(pose.th_rad), math.sin(pose.th_rad)
    ox, oy = pose.x_mm + c * m.x_mm - s * m.y_mm, pose.y_mm + s * m.x_mm + c * m.y_mm
    h = pose.th_rad + math.radians(m.th_deg)
    return ox + range_mm * math.cos(h), oy + range_mm * math.sin(h)


def test_a_reading_becomes_a_world_point_on_its_transducers_axis() -> None:
    mem = _memory()
    pose = Pose(1000.0, -500.0, math.radians(90.0))
    mem.observe([(3, 1000.0)], pose, 0.0)
    # Sonar 3 sits at (166, 27) looking 10° left; the robot faces +y.
    x = 1000.0 - 27.0 - 1000.0 * math.sin(math.radians(10.0))
    y = -500.0 + 166.0 + 1000.0 * math.cos(math.radians(10.0))
    assert mem.points.tolist() == [pytest.approx([x, y])]


def test_an_echo_is_placed_the_range_error_nearer_than_it_read() -> None:
    mem = _memory(range_error_mm=5.0)
    mem.observe([(3, 1000.0), (4, 5000.0)], ORIGIN, 0.0)
    assert mem.points.tolist() == [pytest.approx(_hit(3, 995.0))]
    latest = mem.latest[3]
    assert latest is not None and latest.range_mm == 1000.0   # the reading as read
    # What a reading sees through is judged by the range it read: an echo at 852 mm is placed
    # at 847, which 1000 less clear_mm (150) clears; 995 less 150 would not.
    mem.clear()
    mem.observe([(3, 852.0)], ORIGIN, 0.1)
    assert mem.points.tolist() == [pytest.approx(_hit(3, 847.0))]
    mem.observe([(3, 1000.0)], ORIGIN, 0.2)
    assert mem.points.tolist() == [pytest.approx(_hit(3, 995.0))]
    assert EnvelopeConfig().range_error_mm == 0.0   # off unless configured


def test_only_echoes_below_the_maximum_and_within_the_hit_range_are_kept() -> None:
    mem = _memory(hit_range_mm=3000.0)
    mem.observe([(0, 5000.0), (1, 4999.0), (2, 3001.0), (3, 2999.0), (4, 100.0)], ORIGIN, 0.0)
    assert len(mem) == 2
    assert mem.points.tolist() == [pytest.approx(_hit(3, 2999.0)), pytest.approx(_hit(4, 100.0))]


def test_a_new_hit_replaces_old_points_close_to_it() -> None:
    mem = _memory(merge_mm=50.0)
    mem.observe([(3, 1000.0)], ORIGIN, 0.0)
    mem.observe([(3, 1030.0)], ORIGIN, 0.1)     # 30 mm away: replaces
    assert mem.points.tolist() == [pytest.approx(_hit(3, 1030.0))]
    mem.observe([(3, 1100.0)], ORIGIN, 0.2)     # 70 mm away: both stay
    assert len(mem) == 2


def test_a_longer_reading_through_a_point_clears_it() -> None:
    mem = _memory(clear_mm=150.0)
    mem.observe([(3, 800.0)], ORIGIN, 0.0)
    mem.observe([(3, 900.0)], ORIGIN, 0.1)      # longer, but not clearly: 100 < 150 mm
    assert mem.points.tolist() == [pytest.approx(_hit(3, 800.0)), pytest.approx(_hit(3, 900.0))]
    mem.observe([(3, 1000.0)], ORIGIN, 0.2)     # 200 mm past the first: that one goes
    assert mem.points.tolist() == [pytest.approx(_hit(3, 900.0)), pytest.approx(_hit(3, 1000.0))]
    mem.observe([(3, 5000.0)], ORIGIN, 0.3)     # no echo at all: the space is free
    assert len(mem) == 0


def test_no_echo_clears_nothing_near_its_transducer() -> None:
    # A surface met at a grazing angle returns no echo (specular loss): a point 300 mm off is
    # kept by a reading of nothing, cleared by one that echoed from behind it.
    mem = _memory(clear_mm=150.0, no_echo_keep_mm=500.0)
    mem.observe([(3, 300.0)], ORIGIN, 0.0)
    mem.observe([(3, 5000.0)], ORIGIN, 0.1)
    assert mem.points.tolist() == [pytest.approx(_hit(3, 300.0))]
    mem.observe([(3, 4000.0)], ORIGIN, 0.2)
    assert len(mem) == 0
    # Beyond no_echo_keep_mm, older than no_echo_keep_s, or with no_echo_keep_mm 0, no echo
    # clears as before.
    for keep, first, later in ((500.0, 600.0, 0.1), (500.0, 300.0, 1.5), (0.0, 300.0, 0.1)):
        plain = _memory(clear_mm=150.0, no_echo_keep_mm=keep, no_echo_keep_s=1.0)
        plain.observe([(3, first)], ORIGIN, 0.0)
        plain.observe([(3, 5000.0)], ORIGIN, later)
        assert len(plain) == 0, (keep, first, later)


def test_clearing_needs_the_beam_centre_over_the_point() -> None:
    mem = _memory(clear_cone_deg=15.0)
    mem.observe([(3, 800.0)], ORIGIN, 0.0)
    # Sonar 2 looks 20° left of sonar 3: its cone (30°) reaches the point, its centre does not.
    mem.observe([(2, 5000.0)], ORIGIN, 0.1)
    assert len(mem) == 1
    # Turned 20° right, sonar 2 looks along the old axis of sonar 3 and sees through the point.
    mem.observe([(2, 5000.0)], Pose(0.0, 0.0, math.radians(-20.0)), 0.2)
    assert len(mem) == 0


def test_a_reading_that_stops_short_of_a_point_keeps_it() -> None:
    mem = _memory()
    mem.observe([(3, 1500.0)], ORIGIN, 0.0)
    mem.observe([(3, 700.0)], ORIGIN, 0.1)      # something nearer: the far one may be behind it
    assert len(mem) == 2


def test_points_are_forgotten_after_memory_s() -> None:
    mem = _memory(memory_s=5.0)
    mem.observe([(0, 500.0)], ORIGIN, 0.0)
    mem.observe([(7, 500.0)], ORIGIN, 3.0)
    mem.forget(ORIGIN, 5.0)
    assert len(mem) == 2
    mem.forget(ORIGIN, 5.01)
    assert mem.points.tolist() == [pytest.approx(_hit(7, 500.0))]
    mem.forget(ORIGIN, 8.01)
    assert len(mem) == 0


def test_points_are_forgotten_after_memory_travel_mm_of_driving_not_of_turning() -> None:
    mem = _memory(memory_travel_mm=3000.0, memory_s=1000.0)
    mem.observe([(0, 500.0)], ORIGIN, 0.0)
    for k in range(1, 40):                      # turning on the spot: no travel
        mem.forget(Pose(0.0, 0.0, math.radians(10.0 * k)), 0.1 * k)
    assert len(mem) == 1 and mem.travel_mm == 0.0
    mem.forget(Pose(2000.0, 0.0, 0.0), 5.0)
    mem.forget(Pose(2000.0, 1000.0, 0.0), 6.0)  # 3000 mm driven: still kept
    assert len(mem) == 1
    mem.forget(Pose(2000.0, 1001.0, 0.0), 7.0)
    assert len(mem) == 0


def test_the_count_is_bounded_and_the_oldest_go_first() -> None:
    mem = _memory(memory_points=3, merge_mm=0.0)
    for k in range(5):
        mem.observe([(3, 500.0 + 200.0 * k)], Pose(0.0, 300.0 * k, 0.0), 0.1 * k)
    assert len(mem) == 3
    assert mem.points[0].tolist() == pytest.approx(_hit(3, 900.0, Pose(0.0, 600.0, 0.0)))


def test_bad_readings_are_counted_not_raised() -> None:
    mem = _memory()
    mem.observe([(16, 500.0), (-1, 500.0), (3, math.nan), (4, -5.0), (5, 600.0)], ORIGIN, 0.0)
    assert mem.rejected == 4
    assert len(mem) == 1


def test_latest_keeps_each_sonars_newest_reading_and_where_it_fired() -> None:
    mem = _memory()
    mem.observe([(3, 800.0)], ORIGIN, 0.0)
    mem.observe([(3, 5000.0), (4, 1200.0)], Pose(100.0, 0.0, 0.0), 0.1)
    latest = mem.latest
    assert latest[0] is None
    assert latest[3] is not None and latest[3].range_mm == 5000.0 and latest[3].t_s == 0.1
    assert (latest[3].origin_x_mm, latest[3].origin_y_mm) == (266.0, 27.0)
    assert latest[4] is not None and latest[4].mount_th_deg == pytest.approx(-10.0)


def test_points_are_read_only_and_clear_empties_everything() -> None:
    mem = _memory()
    mem.observe([(3, 800.0)], ORIGIN, 0.0)
    with pytest.raises(ValueError):
        mem.points[0, 0] = 1.0
    mem.clear()
    assert len(mem) == 0 and mem.latest[3] is None
    assert np.asarray(mem.points).shape == (0, 2)


def _arc(index: int, range_mm: float, off_deg: float, pose: Pose = ORIGIN) -> tuple[float, float]:
    """Where an echo ``off_deg`` off sonar ``index``'s axis at ``range_mm`` lies."""
    m = P2DE.sonar_poses[index]
    c, s = math.cos(pose.th_rad), math.sin(pose.th_rad)
    ox, oy = pose.x_mm + c * m.x_mm - s * m.y_mm, pose.y_mm + s * m.x_mm + c * m.y_mm
    h = pose.th_rad + math.radians(m.th_deg + off_deg)
    return ox + range_mm * math.cos(h), oy + range_mm * math.sin(h)


def test_an_echo_becomes_an_arc_across_the_beam_centred_on_the_axis() -> None:
    mem = _memory(beam_deg=30.0, arc_step_mm=25.0, arc_points=11)
    mem.observe([(3, 300.0)], ORIGIN, 0.0)
    # 300 mm x 15 deg = 78.5 mm each side: 4 steps of at most 25 mm, 9 points.
    want = [pytest.approx(_arc(3, 300.0, off)) for off in np.linspace(-15.0, 15.0, 9)]
    assert mem.points.tolist() == want
    gaps = np.hypot(*np.diff(mem.points, axis=0).T)
    assert gaps.max() <= 25.0


def test_a_far_echo_gets_at_most_arc_points_points() -> None:
    mem = _memory(beam_deg=30.0, arc_step_mm=25.0, arc_points=11)
    mem.observe([(3, 2000.0)], ORIGIN, 0.0)
    assert len(mem) == 11
    assert mem.points[5].tolist() == pytest.approx(_hit(3, 2000.0))   # the axis point


def test_the_echo_off_the_axis_is_within_half_a_step_of_the_arc() -> None:
    # A sonar reports the nearest echo anywhere in its cone: an obstacle 12 deg off sonar 3's axis
    # at 400 mm. On the axis alone the point would be 84 mm from where the echo came from.
    echo = np.array(_arc(3, 400.0, 12.0))
    assert np.hypot(*(echo - _hit(3, 400.0))) > 80.0
    mem = _memory(beam_deg=30.0, arc_step_mm=25.0, arc_points=11)
    mem.observe([(3, 400.0)], ORIGIN, 0.0)
    assert np.hypot(*(mem.points - echo).T).min() <= 12.5


def test_a_new_arc_replaces_the_old_one_it_overlaps() -> None:
    mem = _memory(beam_deg=30.0, arc_step_mm=25.0, arc_points=11, merge_mm=50.0)
    mem.observe([(3, 300.0)], ORIGIN, 0.0)
    mem.observe([(3, 310.0)], ORIGIN, 0.1)
    m = P2DE.sonar_poses[3]
    assert len(mem) == 9
    assert np.hypot(mem.points[:, 0] - m.x_mm, mem.points[:, 1] - m.y_mm) == pytest.approx(310.0)


def _in_cone(index: int, point: Any, full_deg: float, pose: Pose = ORIGIN) -> bool:
    """Whether ``point`` lies within ``full_deg`` / 2 of sonar ``index``'s axis (by its bearing)."""
    m = P2DE.sonar_poses[index]
    c, s = math.cos(pose.th_rad), math.sin(pose.th_rad)
    ox, oy = pose.x_mm + c * m.x_mm - s * m.y_mm, pose.y_mm + s * m.x_mm + c * m.y_mm
    off = math.degrees(math.atan2(point[1] - oy, point[0] - ox)) - math.degrees(pose.th_rad)
    off = (off - m.th_deg + 180.0) % 360.0 - 180.0
    return abs(off) <= full_deg / 2.0


def test_a_new_arc_replaces_only_points_inside_its_beam() -> None:
    # Sonars 2 and 3 (30° and 10° left) both echo at 400 mm: the two arcs overlap at one end.
    mem = _memory(beam_deg=30.0, arc_step_mm=25.0, arc_points=11, merge_mm=50.0, carve_s=0.0)
    mem.observe([(2, 400.0)], ORIGIN, 0.0)
    old = mem.points.copy()
    mem.observe([(3, 400.0)], ORIGIN, 0.1)
    new = np.array([_arc(3, 400.0, off) for off in np.linspace(-15.0, 15.0, 11)])
    assert mem.points[-11:].tolist() == [pytest.approx(p) for p in new.tolist()]
    near = [bool(np.hypot(*(new - p).T).min() < 50.0) for p in old]
    inside = [_in_cone(3, p, 32.0) for p in old]   # the beam and a degree each side
    replaced = [n and i for n, i in zip(near, inside, strict=True)]
    # Both cases occur: near points inside the new beam, and near points just outside it.
    assert any(replaced) and any(n and not i for n, i in zip(near, inside, strict=True))
    kept = [p for p, r in zip(old.tolist(), replaced, strict=True) if not r]
    assert mem.points[:-11].tolist() == [pytest.approx(p) for p in kept]


def test_a_later_reading_carves_the_part_of_an_older_arc_it_sees_through() -> None:
    mem = _memory(beam_deg=30.0, arc_step_mm=25.0, arc_points=11, carve_s=1.0,
                  carve_cone_deg=30.0, clear_cone_deg=15.0)
    mem.observe([(3, 600.0)], ORIGIN, 0.0)
    arc = mem.points.copy()
    mem.observe([(4, 5000.0)], ORIGIN, 0.1)     # sonar 4 (10° right) reads free
    seen = [_in_cone(4, p, 30.0) for p in arc]
    assert 0 < sum(seen) < len(arc)
    assert not any(_in_cone(4, p, 15.0) for p in arc)   # carved, not cleared
    assert mem.points.tolist() == [pytest.approx(p) for p, s in zip(arc.tolist(), seen,
                                                                     strict=True) if not s]


def test_an_arc_that_a_reading_sees_through_everywhere_is_kept_whole() -> None:
    mem = _memory(beam_deg=30.0, arc_step_mm=25.0, arc_points=11, carve_s=1.0,
                  carve_cone_deg=90.0, clear_cone_deg=15.0)
    mem.observe([(3, 600.0)], ORIGIN, 0.0)
    arc = mem.points.copy()
    assert all(_in_cone(2, p, 90.0) for p in arc) and not any(_in_cone(2, p, 15.0) for p in arc)
    mem.observe([(2, 5000.0)], ORIGIN, 0.1)     # the echo came from somewhere on the arc
    assert mem.points.tolist() == [pytest.approx(p) for p in arc.tolist()]
    # Without carving, the free reading of sonar 4 in the test above removes nothing.
    plain = _memory(beam_deg=30.0, arc_step_mm=25.0, arc_points=11, carve_s=0.0)
    plain.observe([(3, 600.0)], ORIGIN, 0.0)
    plain.observe([(4, 5000.0)], ORIGIN, 0.1)
    assert len(plain) == len(arc)


def test_a_reading_carves_what_lies_more_than_carve_mm_short_of_it() -> None:
    # Sonar 3's arc at 600 mm; then sonar 4 (10° right) echoes at 680 mm: the part of the arc
    # in sonar 4's beam is 70-80 mm short of that echo, carved with carve_mm 40, not with 150.
    settings = dict(beam_deg=30.0, arc_step_mm=25.0, arc_points=11, carve_s=1.0,
                    carve_cone_deg=30.0, clear_cone_deg=15.0, merge_mm=0.0)
    kept = {}
    for carve_mm in (40.0, 150.0):
        mem = _memory(carve_mm=carve_mm, **settings)
        mem.observe([(3, 600.0)], ORIGIN, 0.0)
        arc = mem.points.copy()
        mem.observe([(4, 680.0)], ORIGIN, 0.1)
        kept[carve_mm] = sum(any(np.allclose(p, q) for q in mem.points) for p in arc)
    assert any(_in_cone(4, p, 30.0) for p in arc)
    assert kept[150.0] == len(arc) > kept[40.0] > 0


def test_no_echo_carves_nothing_near_its_transducer() -> None:
    settings = dict(beam_deg=30.0, arc_step_mm=25.0, arc_points=11, carve_s=1.0,
                    carve_cone_deg=30.0, clear_cone_deg=15.0)
    near = _memory(no_echo_keep_mm=500.0, **settings)
    near.observe([(3, 400.0)], ORIGIN, 0.0)
    arc = near.points.copy()
    near.observe([(4, 5000.0)], ORIGIN, 0.1)    # sonar 4 reads free beside the near arc
    assert any(_in_cone(4, p, 30.0) for p in arc)
    assert near.points.tolist() == [pytest.approx(p) for p in arc.tolist()]
    carved = _memory(no_echo_keep_mm=0.0, **settings)
    carved.observe([(3, 400.0)], ORIGIN, 0.0)
    carved.observe([(4, 5000.0)], ORIGIN, 0.1)
    assert 0 < len(carved) < len(arc)


def test_the_same_readings_again_do_not_grow_the_memory() -> None:
    # A robot standing still hears the same echoes every cycle: each new arc replaces the last,
    # its end points on the beam's edge included.
    mem = _memory(beam_deg=30.0, arc_step_mm=25.0, arc_points=11, merge_mm=50.0)
    readings = [(9, 506.48), (10, 711.79), (3, 640.0)]
    pose = Pose(2970.0, 0.0, 0.3)
    mem.observe(readings, pose, 0.0)
    first = len(mem)
    for k in range(1, 30):
        mem.observe(readings, pose, 0.1 * k)
    assert len(mem) == first
