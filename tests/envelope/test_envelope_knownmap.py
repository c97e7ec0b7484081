"""The known map: which echoes it explains, the arcs it narrows, and the arcs other sonars carve."""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import pytest

from pioneer_bridge.envelope import EnvelopeConfig, KnownMap, Pose, SonarMemory
from protocol import robot_params
from sim.geometry import Box, Circle

P2DE = robot_params("p2de")
ORIGIN = Pose(0.0, 0.0, 0.0)
#: A known wall across the way, its near face 1000 mm ahead of the robot's centre.
WALL = Box(1000.0, -1000.0, 1200.0, 1000.0)


def _memory(known: KnownMap | None = None, **settings: Any) -> SonarMemory:
    return SonarMemory(P2DE.sonar_poses, EnvelopeConfig(**settings), max_range_mm=5000.0,
                       known=known)


def _face_range(index: int, shape_x_mm: float = 1000.0) -> float:
    """Range from sonar ``index`` at the origin pose to the wall's face along its axis."""
    m = P2DE.sonar_poses[index]
    return (shape_x_mm - m.x_mm) / math.cos(math.radians(m.th_deg))


def test_rays_meet_the_known_surface_at_its_range() -> None:
    known = KnownMap([Circle(1000.0, 0.0, 200.0)], tolerance_mm=50.0)
    angles = np.radians([0.0, 5.0, 30.0])
    assert known.ranges_mm(0.0, 0.0, angles)[0] == pytest.approx(800.0)
    assert math.isinf(known.ranges_mm(0.0, 0.0, angles)[2])  # misses the circle
    on, radii = known.place_echo(0.0, 0.0, angles, 830.0)
    assert on.tolist() == [True, True, False]
    assert radii.tolist() == pytest.approx(known.ranges_mm(0.0, 0.0, angles[:2]).tolist())
    on, radii = known.place_echo(0.0, 0.0, angles, 780.0)   # 20 mm nearer than the map
    assert on.tolist() == [True, True, False]
    assert radii.tolist() == pytest.approx((known.ranges_mm(0.0, 0.0, angles[:2]) - 20.0).tolist())
    for far_off in (600.0, 1000.0):
        on, radii = known.place_echo(0.0, 0.0, angles, far_off)
        assert on.tolist() == [False, False, False] and radii.shape == (0,)


def test_an_empty_map_meets_nothing_and_a_bad_tolerance_is_refused() -> None:
    known = KnownMap([], tolerance_mm=80.0)
    assert len(known) == 0
    assert np.isinf(known.ranges_mm(0.0, 0.0, np.zeros(3))).all()
    with pytest.raises(ValueError, match="tolerance_mm"):
        KnownMap([WALL], tolerance_mm=-1.0)


def test_an_echo_from_a_known_surface_is_explained_and_its_arc_narrowed() -> None:
    # Sonar 5 looks 30° right; its beam meets the wall's face at 978-1087 mm across the cone.
    r = _face_range(5)
    whole = _memory(beam_deg=30.0)
    whole.observe([(5, r)], ORIGIN, 0.0)
    mem = _memory(KnownMap([WALL], tolerance_mm=40.0), beam_deg=30.0)
    mem.observe([(5, r)], ORIGIN, 0.0)
    latest = mem.latest[5]
    assert latest is not None and latest.explained
    assert whole.latest[5] is not None and not whole.latest[5].explained
    assert 0 < len(mem) < len(whole)
    # Every kept point lies within the tolerance of the face (x = 1000).
    assert np.abs(mem.points[:, 0] - 1000.0).max() <= 40.0
    assert np.abs(whole.points[:, 0] - 1000.0).max() > 40.0


def test_an_explained_echo_is_placed_on_the_known_surface_without_the_range_error() -> None:
    r = _face_range(5)
    exact = _memory(KnownMap([WALL], tolerance_mm=40.0), beam_deg=30.0, range_error_mm=0.0)
    biased = _memory(KnownMap([WALL], tolerance_mm=40.0), beam_deg=30.0, range_error_mm=20.0)
    for mem in (exact, biased):
        mem.observe([(5, r)], ORIGIN, 0.0)
    assert biased.points.tolist() == exact.points.tolist()
    # An echo the map does not explain (a box 300 mm nearer) gets the error.
    near = _memory(KnownMap([WALL], tolerance_mm=40.0), beam_deg=0.0, range_error_mm=20.0)
    near.observe([(5, r - 300.0)], ORIGIN, 0.0)
    latest = near.latest[5]
    assert latest is not None and not latest.explained
    transducer = np.array([latest.origin_x_mm, latest.origin_y_mm])
    assert np.hypot(*(near.points[0] - transducer)) == pytest.approx(r - 320.0)


@pytest.mark.parametrize("shift_mm", [-300.0, 300.0])
def test_an_echo_nearer_or_farther_than_the_map_is_not_explained(shift_mm: float) -> None:
    # Nearer: something the map does not know stands in front of the wall. Farther: the sound
    # came back from beyond the known surface. Either way the whole arc is kept.
    r = _face_range(3) + shift_mm
    mem = _memory(KnownMap([WALL], tolerance_mm=80.0), beam_deg=30.0)
    mem.observe([(3, r)], ORIGIN, 0.0)
    whole = _memory(beam_deg=30.0)
    whole.observe([(3, r)], ORIGIN, 0.0)
    latest = mem.latest[3]
    assert latest is not None and not latest.explained
    assert mem.points.tolist() == whole.points.tolist()


def test_no_echo_is_never_explained() -> None:
    mem = _memory(KnownMap([WALL], tolerance_mm=80.0), beam_deg=30.0)
    mem.observe([(3, 5000.0)], ORIGIN, 0.0)
    latest = mem.latest[3]
    assert latest is not None and not latest.explained
    assert len(mem) == 0


def _arc_bearings(mem: SonarMemory) -> np.ndarray:
    """Bearing (deg) of each remembered point seen from the origin."""
    return np.degrees(np.arctan2(mem.points[:, 1], mem.points[:, 0]))


def test_a_new_arc_leaves_out_what_another_sonar_just_saw_through() -> None:
    # Sonar 3 (10° left) reads no echo; then sonar 2 (30° left) echoes at 600 mm: the part
    # of its arc inside sonar 3's beam cannot be where the echo came from.
    mem = _memory(beam_deg=30.0, carve_s=1.0, carve_cone_deg=30.0)
    mem.observe([(3, 5000.0)], ORIGIN, 0.0)
    mem.observe([(2, 600.0)], ORIGIN, 0.5)
    whole = _memory(beam_deg=30.0, carve_s=0.0)
    whole.observe([(3, 5000.0)], ORIGIN, 0.0)
    whole.observe([(2, 600.0)], ORIGIN, 0.5)
    assert 0 < len(mem) < len(whole)
    assert _arc_bearings(whole).min() < 22.0
    assert _arc_bearings(mem).min() > 22.0  # sonar 3's beam reaches 25°; seen from the centre


def test_an_old_free_reading_does_not_carve() -> None:
    mem = _memory(beam_deg=30.0, carve_s=1.0)
    mem.observe([(3, 5000.0)], ORIGIN, 0.0)
    mem.observe([(2, 600.0)], ORIGIN, 1.5)  # 1.5 s later: sonar 3's reading is too old
    whole = _memory(beam_deg=30.0, carve_s=0.0)
    whole.observe([(2, 600.0)], ORIGIN, 1.5)
    assert mem.points.tolist() == whole.points.tolist()


def test_an_arc_wholly_seen_through_is_kept_whole() -> None:
    # Sonar 3's echo at 400 mm lies inside sonar 4's beam, which just read no echo: the
    # readings disagree, and the memory keeps the echo rather than nothing.
    mem = _memory(beam_deg=10.0, carve_s=1.0, carve_cone_deg=90.0)
    mem.observe([(4, 5000.0)], ORIGIN, 0.0)
    mem.observe([(3, 400.0)], ORIGIN, 0.1)
    whole = _memory(beam_deg=10.0, carve_s=0.0)
    whole.observe([(3, 400.0)], ORIGIN, 0.1)
    assert mem.points.tolist() == whole.points.tolist()


def test_an_explained_arc_lies_on_the_known_surface_not_in_front_of_it() -> None:
    # A known pillar straight ahead of sonar 3, its surface 450 mm away on the axis. The plain
    # arc at 450 mm across the beam lies in front of the round surface off the axis (the free
    # side, where the limiter would keep its margin from nothing); explained, it lies on it.
    m = P2DE.sonar_poses[3]
    axis = math.radians(m.th_deg)
    pillar = Circle(m.x_mm + 600.0 * math.cos(axis), m.y_mm + 600.0 * math.sin(axis), 150.0)

    def off_surface(mem: SonarMemory) -> np.ndarray:
        return np.hypot(mem.points[:, 0] - pillar.x_mm, mem.points[:, 1] - pillar.y_mm) - 150.0

    plain = _memory(beam_deg=30.0)
    plain.observe([(3, 450.0)], ORIGIN, 0.0)
    assert off_surface(plain).max() > 20.0
    mem = _memory(KnownMap([pillar], tolerance_mm=80.0), beam_deg=30.0)
    mem.observe([(3, 450.0)], ORIGIN, 0.0)
    assert len(mem) > 1 and np.abs(off_surface(mem)).max() < 1e-6
    # An echo 20 mm nearer than the map (drift): the same rays, each point 20 mm nearer along
    # its ray; an echo farther than the map moves nothing farther.
    nearer = _memory(KnownMap([pillar], tolerance_mm=80.0), beam_deg=30.0)
    nearer.observe([(3, 430.0)], ORIGIN, 0.0)
    reach = np.hypot(nearer.points[:, 0] - m.x_mm, nearer.points[:, 1] - m.y_mm)
    mapped = KnownMap([pillar], 80.0).ranges_mm(
        m.x_mm, m.y_mm, np.arctan2(nearer.points[:, 1] - m.y_mm, nearer.points[:, 0] - m.x_mm))
    assert reach == pytest.approx(mapped - 20.0)
    farther = _memory(KnownMap([pillar], tolerance_mm=80.0), beam_deg=30.0)
    farther.observe([(3, 470.0)], ORIGIN, 0.0)
    assert np.abs(off_surface(farther)).max() < 1e-6
