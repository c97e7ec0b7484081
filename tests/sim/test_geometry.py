"""Geometry: distances, containment, intersections and rays on known cases."""

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from sim.geometry import (
    Box,
    Circle,
    Polygon,
    Shape,
    ShapeSet,
    body_corners,
    distance_to_shape,
    point_in_shape,
    point_polyline_distance,
    points_polyline_distance,
    polygon_intersects_shape,
    ray_to_shape,
    segment_segment_distance,
    segments_intersect,
    shape_polyline_distance,
    wall_polygon,
)

SQUARE = Box(0.0, 0.0, 100.0, 100.0)
# A concave "L": the notch (60..100, 60..100) is outside.
ELL = Polygon(((0.0, 0.0), (100.0, 0.0), (100.0, 60.0), (60.0, 60.0), (60.0, 100.0), (0.0, 100.0)))


def test_distance_to_circle_box_polygon() -> None:
    assert distance_to_shape(Circle(0.0, 0.0, 100.0), 300.0, 400.0) == pytest.approx(400.0)
    assert distance_to_shape(Circle(0.0, 0.0, 100.0), 10.0, 10.0) == 0.0
    assert distance_to_shape(SQUARE, 130.0, 140.0) == pytest.approx(50.0)
    assert distance_to_shape(SQUARE, 50.0, -20.0) == pytest.approx(20.0)
    assert distance_to_shape(SQUARE, 50.0, 50.0) == 0.0
    assert distance_to_shape(ELL, 90.0, 90.0) == pytest.approx(30.0)  # to the notch floor
    assert distance_to_shape(ELL, 130.0, 140.0) == pytest.approx(math.hypot(70.0, 40.0))


def test_point_in_concave_polygon() -> None:
    assert point_in_shape(ELL, 30.0, 80.0)
    assert not point_in_shape(ELL, 80.0, 80.0)
    assert not point_in_shape(ELL, -1.0, 50.0)


def test_wall_is_a_thick_segment() -> None:
    wall = wall_polygon((0.0, 0.0), (1000.0, 0.0), 10.0)
    assert point_in_shape(wall, 500.0, 4.9)
    assert not point_in_shape(wall, 500.0, 5.1)
    assert not point_in_shape(wall, 1000.1, 0.0)
    with pytest.raises(ValueError):
        wall_polygon((0.0, 0.0), (0.0, 0.0), 10.0)


def test_segments() -> None:
    assert segments_intersect((0, 0, 10, 10), (0, 10, 10, 0))
    assert segments_intersect((0, 0, 10, 0), (10, 0, 20, 5))  # shared endpoint
    assert not segments_intersect((0, 0, 10, 0), (0, 1, 10, 1))
    assert segment_segment_distance((0, 0, 10, 0), (0, 3, 10, 3)) == pytest.approx(3.0)
    assert segment_segment_distance((0, 0, 10, 0), (13, 4, 20, 4)) == pytest.approx(5.0)


def test_body_corners_follow_the_p2de_rectangle() -> None:
    fl, rl, rr, fr = body_corners(0.0, 0.0, 0.0, 210.0, 301.0, 425.0)
    assert fl == pytest.approx((210.0, 212.5))
    assert rr == pytest.approx((-301.0, -212.5))
    fl, *_ = body_corners(0.0, 0.0, math.pi / 2, 210.0, 301.0, 425.0)
    assert fl == pytest.approx((-212.5, 210.0))


def test_body_intersection_each_kind() -> None:
    body = body_corners(0.0, 0.0, 0.0, 210.0, 301.0, 425.0)
    assert polygon_intersects_shape(body, Circle(300.0, 0.0, 95.0))
    assert not polygon_intersects_shape(body, Circle(310.0, 0.0, 95.0))
    # Circle touching the front-left corner region but not the edges' interior.
    assert not polygon_intersects_shape(body, Circle(280.0, 280.0, 90.0))
    assert polygon_intersects_shape(body, Box(200.0, -10.0, 400.0, 10.0))
    assert not polygon_intersects_shape(body, Box(211.0, -10.0, 400.0, 10.0))
    # Body entirely inside a big box, and a small box entirely inside the body.
    assert polygon_intersects_shape(body, Box(-1000.0, -1000.0, 1000.0, 1000.0))
    assert polygon_intersects_shape(body, Box(-5.0, -5.0, 5.0, 5.0))
    # A thin wall crossing the body with no vertex inside it.
    assert polygon_intersects_shape(body, wall_polygon((0.0, -1000.0), (0.0, 1000.0), 1.0))


def test_ray_hits_and_incidence() -> None:
    hit = ray_to_shape(SQUARE, -50.0, 50.0, 0.0)
    assert hit is not None
    assert hit.range_mm == pytest.approx(50.0)
    assert hit.incidence_rad == pytest.approx(0.0)
    hit = ray_to_shape(SQUARE, -50.0, 0.0, math.radians(30.0))
    assert hit is not None
    assert hit.incidence_rad == pytest.approx(math.radians(30.0))
    assert ray_to_shape(SQUARE, -50.0, 50.0, math.pi) is None
    hit = ray_to_shape(Circle(1000.0, 0.0, 100.0), 0.0, 0.0, 0.0)
    assert hit is not None
    assert hit.range_mm == pytest.approx(900.0)
    assert hit.incidence_rad == pytest.approx(0.0)


def test_vectorised_cast_agrees_with_scalar_rays() -> None:
    shapes: list[Shape] = [
        SQUARE,
        ELL,
        Circle(500.0, 300.0, 80.0),
        wall_polygon((-500, -500), (900, -400), 20),
    ]
    moved_ell = Polygon(tuple((x + 300.0, y + 600.0) for x, y in ELL.points))
    shapes[1] = moved_ell
    batch = ShapeSet(shapes)
    rng = np.random.default_rng(3)
    ox = rng.uniform(-300.0, -100.0, 200)
    oy = rng.uniform(-300.0, 900.0, 200)
    th = rng.uniform(-math.pi, math.pi, 200)
    got = batch.cast(ox, oy, th)
    for k in range(200):
        hits = [
            (h.range_mm, h.incidence_rad, i)
            for i, s in enumerate(shapes)
            if (h := ray_to_shape(s, ox[k], oy[k], th[k])) is not None
        ]
        if not hits:
            assert not math.isfinite(got.range_mm[k])
            assert got.shape_index[k] == -1
            continue
        r, inc, i = min(hits)
        assert got.range_mm[k] == pytest.approx(r)
        assert got.incidence_rad[k] == pytest.approx(inc, abs=1e-6)
        assert got.shape_index[k] == i


def test_shape_set_distances() -> None:
    d = ShapeSet([SQUARE, Circle(0.0, 500.0, 100.0)]).distances(-30.0, 500.0)
    assert d == pytest.approx([math.hypot(30.0, 400.0), 0.0])
    d = ShapeSet([SQUARE, Circle(0.0, 500.0, 100.0)]).distances(-300.0, 500.0)
    assert d[1] == pytest.approx(200.0)


def test_polyline_distances() -> None:
    line = [(0.0, 0.0), (1000.0, 0.0), (1000.0, 1000.0)]
    assert point_polyline_distance(line, 500.0, 30.0) == pytest.approx(30.0)
    assert point_polyline_distance(line, 1100.0, 500.0) == pytest.approx(100.0)
    assert point_polyline_distance(line, -30.0, -40.0) == pytest.approx(50.0)
    got = points_polyline_distance([500.0, 1100.0, -30.0], [30.0, 500.0, -40.0], line)
    assert got == pytest.approx([30.0, 100.0, 50.0])
    assert shape_polyline_distance(Circle(500.0, 400.0, 100.0), line) == pytest.approx(300.0)
    assert shape_polyline_distance(Box(400.0, -10.0, 600.0, 10.0), line) == 0.0
    assert shape_polyline_distance(Box(400.0, 50.0, 600.0, 80.0), line) == pytest.approx(50.0)


@settings(max_examples=200, deadline=None)
@given(st.floats(-2000.0, 2000.0), st.floats(-2000.0, 2000.0))
def test_vectorised_distances_agree_with_scalar(x: float, y: float) -> None:
    shapes: list[Shape] = [
        SQUARE,
        Circle(800.0, -300.0, 120.0),
        wall_polygon((-900, 500), (0, 1500), 15),
    ]
    got = ShapeSet(shapes).distances(x, y)
    for i, shape in enumerate(shapes):
        if not point_in_shape(shape, x, y):
            assert got[i] == pytest.approx(distance_to_shape(shape, x, y), abs=1e-6)
