"""The planning module (paper section 2, docs/controller.md, Public API): known obstacles only.

1. The known obstacles of the world (``World.known_obstacles()``; the unforeseen ones are never
   looked at) are rasterised on an occupancy grid of ``cell_mm`` cells, each inflated by the
   robot's radius (``protocol.robots``) plus ``margin_mm``: a cell is blocked when its centre is
   within that distance of an obstacle (`grid`).
2. A* on the 8-connected grid (octile heuristic, no corner cutting).
3. Line-of-sight shortcutting smooths the cell path into a few straight segments (`smoothing`).
4. The corners are made roundable (`smoothing`): the caller fillets and samples the polyline
   into G (`trajectory.polyline_trajectory`, ``trajectory.fillet_mm``, the path's spacing), and
   that G passes the continuity check, its arcs in free cells like its segments. The planner
   samples it itself before returning, so a path it returns is one the trajectory accepts.

Clearance: every point of a returned path, arcs included, lies in a free cell, so it is farther
than ``inflation - cell_mm / sqrt 2`` from every known obstacle. Every failure is a
`PlanningError` naming the start, the goal and the reason (no passage, start or goal within the
inflation, a corner that cannot be rounded).

Sonar clearance (``planner.sonar_clearance``, the default configuration). The supervisor switches
to avoidance on *every* sonar reading under ``enter_mm`` (eq 15), known obstacles included, so a
path that passes a known obstacle at the bare robot radius + margin makes the robot detour around
an obstacle the planner already went round. With this option the planner first inflates by

    sonar_inflation = max |front sonar mount - rotation centre| + supervisor.leave_mm + cell_mm

An obstacle farther than that from the rotation centre is more than ``leave_mm`` from every
transducer (triangle inequality), so a robot on the path reads it beyond the leave distance and
stays in tracking; one cell absorbs the rasterisation (a free cell's centre is beyond the
inflation, a point in it up to half a diagonal nearer). Where that leaves no path (a corridor
narrower than twice the clearance, or a start or goal near an obstacle), it plans again with the
minimum inflation, robot radius + ``margin_mm``, and the robot will make avoidance detours there.
"""

from __future__ import annotations

import dataclasses
import heapq
import math
from typing import Any

import numpy as np

from pioneer_bridge.control.config import ControllerConfig
from pioneer_bridge.control.grid import Grid, line_of_sight, occupancy_grid
from pioneer_bridge.control.smoothing import make_roundable, shortcut
from pioneer_bridge.control.trajectory import (
    TrajectoryError,
    min_fillet_radius_mm,
    polyline_trajectory,
)
from pioneer_bridge.control.types import FRONT_SONARS
from pioneer_bridge.errors import PlanError

Point = tuple[float, float]

__all__ = [
    "Grid",
    "PlanningError",
    "astar",
    "line_of_sight",
    "occupancy_grid",
    "plan_path",
    "planning_grid",
    "shortcut",
    "sonar_inflation_mm",
]


class PlanningError(PlanError):
    """The one planning error: no collision-free path that the trajectory can sample, or a
    start or goal inside an inflated obstacle. The message names the start, the goal (mm) and
    the reason."""


_MOVES = [(di, dj, math.hypot(di, dj)) for di in (-1, 0, 1) for dj in (-1, 0, 1) if di or dj]


def astar(
    grid: Grid, start: tuple[int, int], goal: tuple[int, int]
) -> list[tuple[int, int]] | None:
    """8-connected A* (diagonals only between two free side cells); None when unreachable.

    Cells are numbered ``i * ny + j``, which orders them as the (i, j) pairs do, so ties on the
    heap break the same way as on the cells themselves.
    """
    nx, ny = int(grid.blocked.shape[0]), int(grid.blocked.shape[1])
    free: list[bool] = (~grid.blocked).ravel().tolist()
    gi, gj = goal
    target = gi * ny + gj
    diag = math.sqrt(2.0) - 1.0
    moves = [(di, dj, di * ny + dj, cost) for di, dj, cost in _MOVES]

    def h(i: int, j: int) -> float:
        dx, dy = abs(i - gi), abs(j - gj)
        return max(dx, dy) + diag * min(dx, dy)

    first = start[0] * ny + start[1]
    best = {first: 0.0}
    parent: dict[int, int] = {}
    heap = [(h(*start), 0.0, first)]
    closed = bytearray(nx * ny)
    while heap:
        _, g, cur = heapq.heappop(heap)
        if cur == target:
            path = [cur]
            while path[-1] in parent:
                path.append(parent[path[-1]])
            return [divmod(c, ny) for c in reversed(path)]
        if closed[cur]:
            continue
        closed[cur] = 1
        ci, cj = divmod(cur, ny)
        for di, dj, step, cost in moves:
            ni, nj = ci + di, cj + dj
            if not (0 <= ni < nx and 0 <= nj < ny):
                continue
            nxt = cur + step
            if not free[nxt] or (di and dj and not (free[cur + di * ny] and free[cur + dj])):
                continue
            ng = g + cost
            if ng < best.get(nxt, math.inf):
                best[nxt] = ng
                parent[nxt] = cur
                heapq.heappush(heap, (ng + h(ni, nj), ng, nxt))
    return None


def sonar_inflation_mm(model: str, leave_mm: float, cell_mm: float) -> float:
    """The inflation at which a robot on the path reads known obstacles beyond ``leave_mm``."""
    from protocol.robots import robot_params

    params = robot_params(model)
    # The front ring (ARIA 0..7) is what the supervisor reads (navigator.NavInput.sonar_mm).
    reach = max(math.hypot(p.x_mm, p.y_mm) for p in params.sonar_poses[:FRONT_SONARS])
    return reach + leave_mm + cell_mm


def plan_path(
    world: Any,
    start_xy: Point,
    goal_xy: Point,
    config: ControllerConfig,
    spacing_mm: float | None = None,
    free_start_mm: float = 0.0,
) -> tuple[Point, ...]:
    """A smoothed polyline from start to goal around the world's known obstacles.

    The polyline, filleted with ``trajectory.fillet_mm`` and sampled every ``spacing_mm``
    (default ``trajectory.spacing_mm``), passes the continuity check (module docstring). With
    ``planner.sonar_clearance`` the sonar inflation is tried first, then the minimum one; the
    error of the minimum one is raised when neither gives a path.

    ``free_start_mm`` > 0: the cells within that distance of the start count as free whatever
    the inflation (a robot already standing near an obstacle plans its way out of there; the
    clearance statement above then holds outside that disc only).
    """
    from protocol.robots import robot_params

    pc = config.planner
    spacing = config.trajectory.spacing_mm if spacing_mm is None else spacing_mm
    minimum = robot_params(world.robot.model).radius_mm + pc.margin_mm
    if pc.sonar_clearance:
        preferred = sonar_inflation_mm(world.robot.model, config.supervisor.leave_mm, pc.cell_mm)
        if preferred > minimum:
            try:
                return _plan(world, start_xy, goal_xy, config, preferred, spacing,
                             free_start_mm)
            except PlanningError:
                pass  # too narrow for the sonar clearance: plan at the minimum below
    return _plan(world, start_xy, goal_xy, config, minimum, spacing, free_start_mm)


def planning_grid(
    world: Any, start_xy: Point, goal_xy: Point, config: ControllerConfig, inflate_mm: float
) -> Grid:
    """The grid the planner searches: the known obstacles, start and goal, plus a free border of
    ``planner.padding_mm`` beyond the inflation, in ``planner.cell_mm`` cells."""
    from sim.geometry import bounding_circle

    pc = config.planner
    shapes = [o.shape for o in world.known_obstacles()]
    xs, ys = [start_xy[0], goal_xy[0]], [start_xy[1], goal_xy[1]]
    for s in shapes:
        cx, cy, r = bounding_circle(s)
        xs += [cx - r, cx + r]
        ys += [cy - r, cy + r]
    pad, cell = pc.padding_mm + inflate_mm, pc.cell_mm
    # Cell edges on multiples of cell_mm: the same obstacles give the same cells whatever the
    # start and goal, and the cell centres are round numbers (the rounding step keeps them).
    x0, y0 = math.floor((min(xs) - pad) / cell) * cell, math.floor((min(ys) - pad) / cell) * cell
    return occupancy_grid(shapes, inflate_mm, cell, (x0, y0, max(xs) + pad, max(ys) + pad))


def _freed(grid: Grid, centre: Point, radius_mm: float) -> Grid:
    """``grid`` with every cell whose centre lies within ``radius_mm`` of ``centre`` free."""
    nx, ny = grid.blocked.shape
    xs = grid.x0_mm + (np.arange(nx) + 0.5) * grid.cell_mm
    ys = grid.y0_mm + (np.arange(ny) + 0.5) * grid.cell_mm
    near = np.hypot(xs[:, None] - centre[0], ys[None, :] - centre[1]) <= radius_mm
    return dataclasses.replace(grid, blocked=grid.blocked & ~near)


def _plan(
    world: Any,
    start_xy: Point,
    goal_xy: Point,
    config: ControllerConfig,
    inflate: float,
    spacing_mm: float,
    free_start_mm: float = 0.0,
) -> tuple[Point, ...]:
    """Plan with one inflation (robot centre to obstacle, mm)."""
    tc = config.trajectory
    where = (
        f"from start ({start_xy[0]:g}, {start_xy[1]:g}) to goal "
        f"({goal_xy[0]:g}, {goal_xy[1]:g}) (mm)"
    )
    if start_xy == goal_xy:
        raise PlanningError(f"no path {where}: start and goal coincide")
    grid = planning_grid(world, start_xy, goal_xy, config, inflate)
    if free_start_mm > 0.0:
        grid = _freed(grid, start_xy, free_start_mm)
    clear = f"{inflate:g} mm (robot radius + margin)"
    s_cell, g_cell = grid.cell_of(*start_xy), grid.cell_of(*goal_xy)
    for name, cell in (("start", s_cell), ("goal", g_cell)):
        if grid.blocked[cell]:
            raise PlanningError(
                f"no path {where}: the {name} lies within {clear} of a known obstacle"
            )
    cells = astar(grid, s_cell, g_cell)
    if cells is None:
        raise PlanningError(f"no path {where}: the known obstacles leave no passage {clear} wide")
    pts: list[Point] = [start_xy] + [grid.centre(*c) for c in cells[1:-1]] + [goal_xy]
    least = min_fillet_radius_mm(spacing_mm, tc.max_turn_deg)
    poly, bad = make_roundable(grid, pts, tc.fillet_mm, least)
    if bad:
        x, y = poly[bad[0]]
        need = (
            f"a radius of {least:.0f} mm (what samples {spacing_mm:g} mm apart, turning at most "
            f"{tc.max_turn_deg:g} deg each, need)"
        )
        if tc.fillet_mm < least:
            raise PlanningError(
                f"no path {where}: the corner at ({x:.0f}, {y:.0f}) needs {need}, more than "
                f"trajectory.fillet_mm ({tc.fillet_mm:g} mm)"
            )
        raise PlanningError(
            f"no path {where}: the corner at ({x:.0f}, {y:.0f}) cannot be rounded to {need} "
            f"while staying {clear} clear of the known obstacles"
        )
    try:
        polyline_trajectory(poly, spacing_mm, tc.fillet_mm, tc.gap_factor, tc.max_turn_deg)
    except TrajectoryError as exc:  # a defect of the rounding step, reported as planning's own
        raise PlanningError(f"no path {where}: the path cannot be sampled ({exc})") from None
    return tuple(poly)
