"""The metrics' vectorised body distances agree with sim.geometry's exact scalar ones."""

from __future__ import annotations

import math

import numpy as np

from pioneer_bridge.bench.metrics import (
    BodySpec,
    RunTrace,
    body_shape_distance,
    circle_body_distances,
    convex_body_distances,
    reference_distances_mm,
)
from sim.geometry import Box, Circle, Polygon, distance_to_shape, wall_polygon


def _trace(n: int, rng: np.random.Generator) -> RunTrace:
    x = rng.uniform(-1500, 1500, n)
    y = rng.uniform(-1500, 1500, n)
    th = rng.uniform(-math.pi, math.pi, n)
    return RunTrace(np.arange(n, dtype=np.float64) * 0.1, x, y, th, np.zeros(n), ("track",) * n)


def test_circle_and_convex_distances_match_the_scalar_geometry() -> None:
    rng = np.random.default_rng(5)
    body = BodySpec()
    trace = _trace(400, rng)
    circle = Circle(100.0, -50.0, 200.0)
    box = Box(-300.0, 200.0, 250.0, 500.0)
    wall = wall_polygon((-800.0, -900.0), (700.0, 300.0), 150.0)
    vec_c = circle_body_distances(trace, circle, body)
    vec_b = convex_body_distances(trace, np.asarray(box_vertices(box)), body)
    vec_w = convex_body_distances(trace, np.asarray(ccw(wall)), body)
    for k in range(len(trace.t_s)):
        pose = (float(trace.x_mm[k]), float(trace.y_mm[k]), float(trace.th_rad[k]))
        assert abs(vec_c[k] - body_shape_distance(body, *pose, circle)) < 1e-6
        assert abs(vec_b[k] - body_shape_distance(body, *pose, box)) < 1e-6
        assert abs(vec_w[k] - body_shape_distance(body, *pose, wall)) < 1e-6
    assert (vec_c == 0).any() and (vec_c > 0).any()  # both cases exercised


def test_reference_distances_match_distance_to_shape() -> None:
    rng = np.random.default_rng(2)
    ref = rng.uniform(-1000, 1000, (200, 2))
    for shape in (Circle(0.0, 0.0, 250.0), Box(-200.0, -100.0, 300.0, 400.0)):
        vec = reference_distances_mm(shape, ref)
        exact = [distance_to_shape(shape, float(x), float(y)) for x, y in ref]
        assert np.allclose(vec, exact)


def box_vertices(box: Box) -> list[tuple[float, float]]:
    return [
        (box.min_x_mm, box.min_y_mm),
        (box.max_x_mm, box.min_y_mm),
        (box.max_x_mm, box.max_y_mm),
        (box.min_x_mm, box.max_y_mm),
    ]


def ccw(poly: Polygon) -> list[tuple[float, float]]:
    pts = list(poly.points)
    area = sum(
        pts[i][0] * pts[(i + 1) % len(pts)][1] - pts[(i + 1) % len(pts)][0] * pts[i][1]
        for i in range(len(pts))
    )
    return pts if area > 0 else pts[::-1]
