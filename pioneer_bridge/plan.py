"""What the daemon is to drive: the world, the start pose, the reference and the controller.

Built once at start-up from the configuration (`build_plan`; every problem is a `PlanError`
naming the file and key, so `run` exits 2 before anything starts), and again when the control
socket sends a new path (`load_path_file`) or a goal (`plan_goto`). The world format is read only
by `sim.world` (the one loader); trajectories, the planner and the navigator come from
`pioneer_bridge.control`.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from pioneer_bridge.config import DaemonConfig, StartPose
from pioneer_bridge.cycle.loop import ControlLoop
from pioneer_bridge.envelope import Envelope
from pioneer_bridge.errors import ConfigError, PlanError
from pioneer_bridge.tomltext import toml_value
from sim.world import (
    CsvPath,
    PathSpec,
    PlanPath,
    PolylinePath,
    World,
    WorldError,
    load_world,
    parse_world,
)

#: `goto` plans only inside the known map: the known obstacles' bounding box grown by this much
#: (and around the robot when the map is empty); a goal outside is refused before any search.
GOTO_MARGIN_MM = 5_000.0
GOTO_EMPTY_MAP_REACH_MM = 20_000.0

#: Smallest reference spacing accepted (the paper samples every 20 mm; a robot cycle moves
#: tens of mm, so 1 mm is already far finer than useful).
MIN_SPACING_MM = 1.0




@dataclass(frozen=True, slots=True)
class RunPlan:
    """Everything about the path to follow, independent of the link."""

    world: World | None  # the world the path came from (obstacles for the log and for goto)
    world_file: Path | None  # attached to the log
    start: StartPose
    model: str | None  # None: take the subclass the robot reports
    trajectory: Any  # control.trajectory.Trajectory, or None: no path (stand still)
    controller: Any  # control.config.ControllerConfig
    description: str

    def known_shapes(self) -> tuple[Any, ...]:
        """The shapes of the world's known obstacles (the planner's map; none without world)."""
        return () if self.world is None else self.world.known_shapes()

    def make_navigator(self, model: str) -> Any:
        """A fresh navigator on this plan's trajectory for robot ``model`` (None without path)."""
        if self.trajectory is None:
            return None
        from pioneer_bridge.control.navigator import Navigator

        return Navigator(_for_model(self.controller, model), self.trajectory)

    def make_loop(self, model: str, cfg: DaemonConfig) -> ControlLoop:
        """The control loop for this plan on robot ``model``."""
        from protocol import robot_params

        try:
            params = robot_params(model)
        except ValueError as exc:
            raise PlanError(f"robot model {model!r}: {exc}") from None
        # The robot's calibration ([odometry], `pioneer-bridge calibrate`) in its odometry.
        params = dataclasses.replace(params, odometry_correction=cfg.odometry)
        navigator = self.make_navigator(model)
        return ControlLoop(params, start=self.start, limits=cfg.limits, safety_cfg=cfg.safety,
                           navigator=navigator,
                           trajectory_len=0 if self.trajectory is None else self.trajectory.n + 1,
                           envelope=Envelope(params, cfg.envelope, self.known_shapes()),
                           reference=self.trajectory, replanner=self.make_replanner(model),
                           detour_rules=cfg.detour)

    def make_replanner(self, model: str) -> Any:
        """The cycle's detour planner for robot ``model`` around this plan's known obstacles
        (`pioneer_bridge.control.detour`), with a fresh navigator on each detour."""
        from pioneer_bridge.control.detour import detour_planner
        from pioneer_bridge.control.navigator import Navigator

        controller = _for_model(self.controller, model)
        return detour_planner(self.known_shapes(), controller, model,
                              lambda trajectory: Navigator(controller, trajectory))


def _for_model(controller: Any, model: str) -> Any:
    if getattr(controller, "robot_model", model) == model:
        return controller
    return dataclasses.replace(controller, robot_model=model)


def load_controller(name: str) -> Any:
    """The controller's `load_controller_config`, errors as PlanError."""
    from pioneer_bridge.control.config import load_controller_config

    try:
        return load_controller_config(name)
    except (ConfigError, OSError) as exc:
        raise PlanError(f"controller: {exc}") from None


def build_plan(cfg: DaemonConfig) -> RunPlan:
    """The plan of a `run`: world / CSV / shape from the configuration (or flags)."""
    controller = load_controller(cfg.controller)
    source = cfg.path
    world: World | None = None
    world_file: Path | None = None
    traj_world: World | None = None  # the world the trajectory is built in (planned paths)
    spec: PathSpec | None = None
    description = "no path"
    where = str(cfg.source) if cfg.source is not None else "configuration"
    if source.world is not None:
        world = _load_world(source.world)
        world_file = source.world
        spec = world.path
        if spec is None:
            raise PlanError(f"{source.world}: path: the world file has no [path] table")
        description = f"world {source.world.name} ({type(spec).__name__})"
    elif source.csv is not None:
        _check_file(source.csv, "--path / [path] csv")
        spec = CsvPath(source.csv.resolve(), controller.trajectory.spacing_mm)
        description = f"csv {source.csv.name}"
    elif source.shape is not None:
        shape_world = _shape_world(source.shape, cfg.source)
        traj_world = shape_world
        spec = shape_world.path
        description = f"shape {source.shape.get('kind')} from {where}"
    model = cfg.model or (world.robot.model if world is not None else None)
    start = cfg.start
    if start is None:
        start = (StartPose(world.robot.x_mm, world.robot.y_mm, world.robot.th_deg)
                 if world is not None else StartPose())
    trajectory = None
    if spec is not None:
        trajectory = _trajectory(spec, world or traj_world, controller,
                                 (start.x_mm, start.y_mm), model or "p2de")
    return RunPlan(world=world, world_file=world_file, start=start, model=model,
                   trajectory=trajectory, controller=controller, description=description)


def load_path_file(file: Path, current: RunPlan, model: str | None,
                   here_xy: tuple[float, float] | None = None) -> RunPlan:
    """A new path (world file with a [path], or a CSV) to follow from where the robot is
    (``here_xy``; default the run's start), which is where a planned path starts."""
    _check_file(file, "file")
    if file.suffix.lower() == ".csv":
        spec: PathSpec = CsvPath(file.resolve(), current.controller.trajectory.spacing_mm)
        trajectory = _trajectory(spec, current.world, current.controller, None, model or "p2de")
        return dataclasses.replace(current, trajectory=trajectory, description=f"csv {file.name}")
    world = _load_world(file)
    if world.path is None:
        raise PlanError(f"{file}: path: the world file has no [path] table")
    start_xy = here_xy if here_xy is not None else (current.start.x_mm, current.start.y_mm)
    trajectory = _trajectory(world.path, world, current.controller, start_xy, model or "p2de")
    return dataclasses.replace(current, world=world, world_file=file, trajectory=trajectory,
                               description=f"world {file.name} ({type(world.path).__name__})")


def check_goal(current: RunPlan, start_xy: tuple[float, float],
               goal_xy: tuple[float, float]) -> None:
    """Refuse (PlanError) a goal outside the planning area before any search: the known
    obstacles' bounding box grown by GOTO_MARGIN_MM, or within GOTO_EMPTY_MAP_REACH_MM of the
    robot on a map without known obstacles."""
    from sim.geometry import bounding_circle

    gx, gy = goal_xy
    if not (math.isfinite(gx) and math.isfinite(gy)):
        raise PlanError(f"goal ({gx}, {gy}): not a finite position")
    shapes = [] if current.world is None else [o.shape for o in current.world.known_obstacles()]
    if not shapes:
        reach = math.hypot(gx - start_xy[0], gy - start_xy[1])
        if reach > GOTO_EMPTY_MAP_REACH_MM:
            raise PlanError(
                f"goal ({gx:.0f}, {gy:.0f}) mm is {reach / 1000:.1f} m from the robot; with no "
                f"known obstacles goto plans within {GOTO_EMPTY_MAP_REACH_MM / 1000:g} m")
        return
    circles = [bounding_circle(s) for s in shapes]
    lo_x = min(min(cx - r for cx, _, r in circles), start_xy[0]) - GOTO_MARGIN_MM
    hi_x = max(max(cx + r for cx, _, r in circles), start_xy[0]) + GOTO_MARGIN_MM
    lo_y = min(min(cy - r for _, cy, r in circles), start_xy[1]) - GOTO_MARGIN_MM
    hi_y = max(max(cy + r for _, cy, r in circles), start_xy[1]) + GOTO_MARGIN_MM
    if not (lo_x <= gx <= hi_x and lo_y <= gy <= hi_y):
        raise PlanError(
            f"goal ({gx:.0f}, {gy:.0f}) mm is outside the planning area x {lo_x:.0f}..{hi_x:.0f},"
            f" y {lo_y:.0f}..{hi_y:.0f} mm (the known map plus {GOTO_MARGIN_MM / 1000:g} m)")


def plan_goto(current: RunPlan, start_xy: tuple[float, float], goal_xy: tuple[float, float],
              model: str | None) -> RunPlan:
    """Plan around the known obstacles of the current world from ``start_xy`` to ``goal_xy``."""
    from pioneer_bridge.control.planner import plan_path

    world = current.world or parse_world("", Path("<no world>"))
    if model is not None and world.robot.model != model:
        world = dataclasses.replace(world, robot=dataclasses.replace(world.robot, model=model))
    points = plan_path(world, start_xy, goal_xy, current.controller)  # PlanningError: a PlanError
    spec = PolylinePath(tuple(points), current.controller.trajectory.spacing_mm)
    trajectory = _trajectory(spec, world, current.controller, start_xy, model or "p2de")
    return dataclasses.replace(
        current, trajectory=trajectory,
        description=f"goto ({goal_xy[0]:.0f}, {goal_xy[1]:.0f}) via {len(points)} points")


def _check_file(path: Path, key: str) -> None:
    if not path.is_file():
        raise PlanError(f"{path}: {key}: no such file")


def _load_world(path: Path) -> World:
    try:
        return load_world(path)
    except WorldError as exc:
        raise PlanError(str(exc)) from None


def _shape_line(key: str, value: Any) -> str:
    """One line of the shape table, refusing what the world loader must not be given."""
    def finite(v: Any) -> bool:
        if isinstance(v, list | tuple):
            return all(finite(x) for x in v)
        return not isinstance(v, float) or math.isfinite(v)
    if not finite(value):
        raise PlanError(f"{key}: {value} is not finite")
    try:
        return f"{key} = {toml_value(value)}"
    except TypeError:
        raise PlanError(f"{key}: unsupported value {value!r}") from None


def _shape_world(shape: dict[str, Any] | Any, source: Path | None) -> World:
    """Parse a configuration's shape `[path]` table with the world loader (one parser)."""
    where = source if source is not None else Path("<configuration>")
    try:
        lines = [_shape_line(key, value) for key, value in dict(shape).items()]
    except PlanError as exc:
        raise PlanError(f"{where}: [path]: {exc}") from None
    try:
        return parse_world("[path]\n" + "\n".join(lines) + "\n", where)
    except WorldError as exc:
        raise PlanError(str(exc)) from None


def _trajectory(spec: PathSpec, world: World | None, controller: Any,
                start_xy: tuple[float, float] | None, model: str) -> Any:
    """The controller's trajectory for ``spec``; errors as PlanError naming the source.

    A planned path (`PlanPath`) starts where the robot is (``start_xy``), not necessarily at the
    world file's start, and plans with the body of the robot actually driven (``model``).
    """
    from pioneer_bridge.control import trajectory_from_path_spec

    where = f"{world.source}: " if world is not None else ""
    if not spec.spacing_mm >= MIN_SPACING_MM:
        # The loader accepts any positive spacing; a tiny one would ask for billions of samples.
        raise PlanError(f"{where}path.spacing_mm: {spec.spacing_mm:g} mm is below the "
                        f"{MIN_SPACING_MM:g} mm this daemon accepts")
    if isinstance(spec, PlanPath):
        if world is None or start_xy is None:
            raise PlanError("path: a planned path needs a world and a start")
        world = dataclasses.replace(world, robot=dataclasses.replace(
            world.robot, x_mm=start_xy[0], y_mm=start_xy[1], model=model))
    try:
        return trajectory_from_path_spec(spec, world, _for_model(controller, model))
    except (PlanError, WorldError, OSError) as exc:
        raise PlanError(f"{where}path: {exc}") from None
    except MemoryError:
        raise PlanError(f"{where}path.spacing_mm: {spec.spacing_mm:g} mm gives more samples "
                        f"than fit in memory") from None
