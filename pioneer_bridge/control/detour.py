"""A detour around what blocks the path: the planner, given what the sonar saw (pure).

When the safety envelope keeps the robot from going on along its reference (a passage narrower
than the body and the envelope's margin, or one that its sonar memory closes), the robot would
stand there for good. A detour plans a new way from where the robot stands back to the
reference beyond the blockage, around the known obstacles *and* the points the sonar memory
holds, each taken as a small obstacle of radius ``point_radius_mm``:

1. The sensed points within ``reach_mm`` of the robot, thinned to one per ``thin_mm`` square
   (the planner rasterises each one), become obstacles of the planning map beside the known
   ones.
2. The rejoin point is the first reference sample at least ``rejoin_after_mm`` along the path
   past the robot's closest sample whose distance from every sensed point exceeds the
   planner's minimum inflation (robot radius + ``planner.margin_mm``) by ``rejoin_clear_mm``,
   and whose distance from every known obstacle exceeds that inflation by a grid cell (the
   planner refuses a goal within it); the end of the path if none is.
3. The planner (`pioneer_bridge.control.planner.plan_path`) plans from the robot to the
   rejoin point, with the cells within ``free_start_mm`` of the robot counted free: the robot
   stands within the inflation of what blocks it, and must be let out of there.
4. The new reference is the planned polyline followed by the old reference from the rejoin
   point on (every ``stride``-th sample, so that the fillets have room), filleted and sampled
   as any planned path.

When the corner at the rejoin point cannot be rounded within the path's turn limit, the
rejoin point moves 0.5 m, then 1 m, farther on. A planning failure gives its reason (a string)
instead of a detour: the robot keeps standing, and the caller may try again later. The
envelope still has the last word on every command, along a detour as anywhere.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
import numpy.typing as npt

from pioneer_bridge.control.config import ControllerConfig
from pioneer_bridge.control.planner import plan_path
from pioneer_bridge.control.trajectory import Trajectory, polyline_trajectory
from pioneer_bridge.errors import PlanError

__all__ = ["Detour", "DetourSettings", "detour_planner", "plan_detour", "point_radius_mm"]

FloatArray = npt.NDArray[np.float64]


@dataclass(frozen=True, slots=True)
class DetourSettings:
    """How a detour is planned (the module docstring has the steps)."""

    reach_mm: float = 3000.0
    thin_mm: float = 50.0
    point_radius_mm: float = 50.0
    rejoin_after_mm: float = 1000.0
    rejoin_clear_mm: float = 150.0
    free_start_mm: float = 400.0
    stride: int = 10
    #: beyond half the body's width and the envelope's margin, the centre line keeps this much
    #: more from a sensed point (room for the tracking's own error)
    track_slack_mm: float = 50.0


@dataclass(frozen=True, slots=True)
class Detour:
    """A planned detour: the new reference, and what it is, for the log."""

    trajectory: Trajectory
    sensed_points: int
    rejoin_index: int  # the old reference's sample where the detour rejoins it
    detour_mm: float  # length of the planned part, robot to rejoin point

    def describe(self) -> str:
        """One line for people."""
        return (f"detour of {self.detour_mm / 1000.0:.1f} m around {self.sensed_points} sensed "
                f"points, back on the path at sample {self.rejoin_index}")


@dataclass(frozen=True, slots=True)
class _Start:
    model: str


@dataclass(frozen=True, slots=True)
class _Obstacle:
    shape: Any


@dataclass(frozen=True, slots=True)
class _PlanningMap:
    """What `plan_path` reads of a world: the robot's model and the obstacles it may know."""

    robot: _Start
    obstacles: tuple[_Obstacle, ...]

    def known_obstacles(self) -> tuple[_Obstacle, ...]:
        return self.obstacles


def _thinned(points: FloatArray, origin: tuple[float, float], reach_mm: float,
             cell_mm: float) -> FloatArray:
    """The points within ``reach_mm`` of ``origin``, one per ``cell_mm`` square (the first)."""
    if not points.shape[0]:
        return np.zeros((0, 2))
    near = points[np.hypot(points[:, 0] - origin[0], points[:, 1] - origin[1]) <= reach_mm]
    if not near.shape[0]:
        return near
    _, first = np.unique(np.floor(near / cell_mm).astype(np.int64), axis=0, return_index=True)
    return np.asarray(near[np.sort(first)], dtype=np.float64)


def _rejoin_index(reference: Trajectory, i_from: int, sensed: FloatArray, clear_mm: float,
                  after_mm: float, known_shapes: Sequence[Any] = (),
                  known_clear_mm: float = 0.0) -> int:
    """The first sample ``after_mm`` along the path past ``i_from`` that is ``clear_mm`` from
    every sensed point and ``known_clear_mm`` from every known shape; the last sample if none
    is."""
    from sim.geometry import distance_to_shape

    along = reference.arc_mm()
    start = int(np.searchsorted(along, along[i_from] + after_mm))
    if start >= reference.n:
        return reference.n
    candidates = np.arange(start, reference.n + 1)
    if sensed.shape[0]:
        nearest = np.hypot(reference.x_mm[start:, None] - sensed[:, 0],
                           reference.y_mm[start:, None] - sensed[:, 1]).min(axis=1)
        candidates = candidates[nearest > clear_mm]
    for k in candidates.tolist():  # in order; most are clear of the known obstacles
        x, y = float(reference.x_mm[k]), float(reference.y_mm[k])
        if all(distance_to_shape(shape, x, y) > known_clear_mm for shape in known_shapes):
            return int(k)
    return reference.n


def _plan_to(reference: Trajectory, rejoin: int, start_xy: tuple[float, float],
             world: _PlanningMap, config: ControllerConfig,
             s: DetourSettings) -> tuple[tuple[tuple[float, float], ...], Trajectory] | str:
    """The planned polyline to the reference's sample ``rejoin``, and the new reference: that
    polyline, then the old reference from two fillets past the rejoin point on (every
    ``stride``-th sample), so that the corner at the rejoin point has room to be rounded."""
    goal = (float(reference.x_mm[rejoin]), float(reference.y_mm[rejoin]))
    if math.hypot(goal[0] - start_xy[0], goal[1] - start_xy[1]) < config.planner.cell_mm:
        return "the robot is already at the rejoin point"
    tc = config.trajectory
    first = rejoin + max(1, math.ceil(2.0 * tc.fillet_mm / reference.spacing_mm))
    rest = [(float(reference.x_mm[k]), float(reference.y_mm[k]))
            for k in range(first, reference.n, s.stride)]
    if rejoin < reference.n:
        rest.append((float(reference.x_mm[-1]), float(reference.y_mm[-1])))
    try:
        planned = plan_path(world, start_xy, goal, config, free_start_mm=s.free_start_mm)
        trajectory = polyline_trajectory(list(planned) + rest, tc.spacing_mm, tc.fillet_mm,
                                         tc.gap_factor, tc.max_turn_deg)
    except PlanError as exc:
        return str(exc)
    return planned, trajectory


def point_radius_mm(model: str, config: ControllerConfig, keep_mm: float,
                    settings: DetourSettings | None = None) -> float:
    """The radius a sensed point is planned round as. The envelope keeps the body ``keep_mm``
    (its margin) from every point, so a centre line passing one nearer than half the body's
    width + ``keep_mm`` + the tracking's slack would be stopped on its own detour, and be
    blocked again. The planner's inflation (robot radius + its margin) already keeps that at
    the envelope's default margin; a wider margin grows the points."""
    from protocol import robot_params

    s = settings or DetourSettings()
    half_width = robot_params(model).width_mm / 2.0
    return max(s.point_radius_mm,
               half_width + keep_mm + s.track_slack_mm - _inflation_mm(model, config))


def _inflation_mm(model: str, config: ControllerConfig) -> float:
    """The planner's minimum inflation of an obstacle: the robot's radius + its margin."""
    from protocol import robot_params

    return robot_params(model).radius_mm + config.planner.margin_mm


def plan_detour(reference: Trajectory, i_from: int, start_xy: tuple[float, float],
                sensed_points: FloatArray, known_shapes: Sequence[Any],
                config: ControllerConfig, model: str,
                settings: DetourSettings | None = None, keep_mm: float = 0.0) -> Detour | str:
    """A detour from ``start_xy`` (the robot, world mm) back to ``reference`` past its sample
    ``i_from``, around ``known_shapes`` and ``sensed_points`` ((N, 2) world mm), passing the
    points far enough for the body to keep ``keep_mm`` (the envelope's margin) from them; or,
    when there is none, the reason (a string)."""
    from sim.geometry import Circle

    s = settings or DetourSettings()
    sensed = _thinned(np.asarray(sensed_points, dtype=np.float64).reshape(-1, 2), start_xy,
                      s.reach_mm, s.thin_mm)
    minimum = _inflation_mm(model, config)
    radius = point_radius_mm(model, config, keep_mm, s)
    # The planner refuses a goal within its inflation of a known obstacle, and the reference
    # given may pass nearer than that: such samples are no rejoin point either.
    rejoin = _rejoin_index(reference, max(0, min(i_from, reference.n)), sensed,
                           minimum + radius + s.rejoin_clear_mm, s.rejoin_after_mm,
                           known_shapes, minimum + config.planner.cell_mm)
    obstacles = tuple(_Obstacle(shape) for shape in known_shapes) + tuple(
        _Obstacle(Circle(float(x), float(y), radius)) for x, y in sensed)
    world = _PlanningMap(_Start(model), obstacles)
    reason = ""
    # A rejoin corner too sharp to round within the path's turn limit: rejoin farther on.
    for extra_mm in (0.0, 500.0, 1000.0):
        j = min(reference.n, rejoin + round(extra_mm / reference.spacing_mm))
        found = _plan_to(reference, j, start_xy, world, config, s)
        if not isinstance(found, str):
            planned, trajectory = found
            length = float(sum(math.hypot(b[0] - a[0], b[1] - a[1])
                               for a, b in zip(planned[:-1], planned[1:], strict=True)))
            return Detour(trajectory, int(sensed.shape[0]), j, length)
        reason = found
        if j == reference.n:
            break
    return reason


def detour_planner(known_shapes: Sequence[Any], config: ControllerConfig, model: str,
                   make_navigator: Callable[[Trajectory], Any],
                   settings: DetourSettings | None = None) -> Callable[..., Any]:
    """The control cycle's replanner (`pioneer_bridge.cycle.loop.Replanner`): a detour off the
    reference in use for the robot at ``pose``, and a fresh navigator (``make_navigator``) on
    it; or why there is none."""

    def replan(reference: Trajectory, pose: Any, i_min: int, points: FloatArray,
               keep_mm: float) -> tuple[Any, Detour] | str:
        found = plan_detour(reference, i_min, (float(pose.x_mm), float(pose.y_mm)), points,
                            known_shapes, config, model, settings, keep_mm)
        if isinstance(found, str):
            return found
        return make_navigator(found.trajectory), found

    return replan
