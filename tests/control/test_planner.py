"""The planner: inflated grid of the known obstacles, A*, shortcutting; unforeseen ones unseen."""

from __future__ import annotations

import math
from collections.abc import Sequence
from pathlib import Path

import numpy as np
import pytest

from pioneer_bridge.control import (
    PlanningError,
    load_controller_config,
    plan_path,
    polyline_trajectory,
    world_trajectory,
)
from pioneer_bridge.control.planner import occupancy_grid
from sim.geometry import Shape
from sim.world import World

CFG = load_controller_config("default")
INFLATE = 250.0 + CFG.planner.margin_mm  # Pioneer 2 radius (P2OS.md §6.1) + margin

WORLD = """
[robot]
model = "p2dx"
start = [0.0, 0.0, 0.0]
[path]
kind = "plan"
goal = [{gx}, 0.0]
{obstacles}
"""

WALL = """
[[obstacles]]
kind = "wall"
from = [2000.0, -1500.0]
to = [2000.0, 1500.0]
thickness = 200.0
known = {known}
"""


def _world(tmp_path: Path, obstacles: str, gx: float = 4000.0) -> World:
    from sim.world import load_world

    path = tmp_path / "w.toml"
    path.write_text(WORLD.format(gx=gx, obstacles=obstacles))
    return load_world(path)


def _clearance(points: Sequence[tuple[float, float]], shapes: Sequence[Shape]) -> float:
    from sim.geometry import distance_to_shape

    t = polyline_trajectory(points, 20.0, CFG.trajectory.fillet_mm)
    return min(
        distance_to_shape(s, float(x), float(y))
        for s in shapes
        for x, y in zip(t.x_mm, t.y_mm, strict=True)
    )


def test_path_goes_around_a_known_wall_with_the_inflation_kept(tmp_path: Path) -> None:
    world = _world(tmp_path, WALL.format(known="true"))
    points = plan_path(world, (0.0, 0.0), (4000.0, 0.0), CFG)
    assert points[0] == (0.0, 0.0) and points[-1] == (4000.0, 0.0)
    assert 3 <= len(points) <= 6  # smoothed into a few segments
    shapes = [o.shape for o in world.known_obstacles()]
    assert _clearance(points, shapes) >= INFLATE - CFG.planner.cell_mm
    assert max(abs(y) for _, y in points) >= 1500.0  # around an end of the wall


def test_unforeseen_obstacles_are_not_seen(tmp_path: Path) -> None:
    world = _world(tmp_path, WALL.format(known="false"))
    assert plan_path(world, (0.0, 0.0), (4000.0, 0.0), CFG) == ((0.0, 0.0), (4000.0, 0.0))


def test_no_path_names_start_and_goal(tmp_path: Path) -> None:
    ring = "".join(
        f'[[obstacles]]\nkind = "wall"\nfrom = [{a}, {b}]\nto = [{c}, {d}]\nthickness = 100.0\n'
        for a, b, c, d in [
            (3000, -1000, 5000, -1000),
            (5000, -1000, 5000, 1000),
            (5000, 1000, 3000, 1000),
            (3000, 1000, 3000, -1000),
        ]
    )
    world = _world(tmp_path, ring)
    with pytest.raises(PlanningError, match=r"from start \(0, 0\) to goal \(4000, 0\)"):
        plan_path(world, (0.0, 0.0), (4000.0, 0.0), CFG)


def test_goal_inside_an_inflated_obstacle(tmp_path: Path) -> None:
    world = _world(tmp_path, WALL.format(known="true"))
    with pytest.raises(PlanningError, match=r"goal \(2200, 0\): the goal lies within 350 mm"):
        plan_path(world, (0.0, 0.0), (2200.0, 0.0), CFG)


def test_plan_world_gives_a_continuous_trajectory(tmp_path: Path) -> None:
    world = _world(tmp_path, WALL.format(known="true"))
    t = world_trajectory(world, CFG)
    assert t.point(t.n)[:2] == pytest.approx((4000.0, 0.0))
    assert np.abs(np.diff(np.unwrap(t.alpha_rad))).max() < math.radians(CFG.trajectory.max_turn_deg)


def test_rasterisation_of_each_shape_kind() -> None:
    from sim.geometry import Box, Circle, Polygon

    shapes = [
        Circle(0.0, 0.0, 100.0),
        Box(500.0, -50.0, 700.0, 50.0),
        Polygon(((1000.0, 0.0), (1200.0, 0.0), (1100.0, 200.0))),
    ]
    grid = occupancy_grid(shapes, 50.0, 10.0, (-300.0, -300.0, 1500.0, 500.0))
    for x, y, blocked in [
        (0, 0, True),
        (140, 0, True),
        (160, 0, False),
        (600, 90, True),
        (600, 110, False),
        (1100, 100, True),
        (1100, -40, True),
        (1100, -60, False),
    ]:
        i, j = grid.cell_of(x, y)
        assert bool(grid.blocked[i, j]) is blocked, (x, y)
