"""The world file (TOML, millimetres and degrees): the one loader for every part of the project.

The emulator, the daemon's planner, the daemon and the benchmark all call :func:`load_world`, so
a world means the same thing everywhere. This module is pure apart from reading the file (and
checking that a ``csv`` path file exists); it imports only :mod:`sim.geometry` and
:mod:`protocol`, never the emulator's server or I/O, so the daemon may import it.

Format::

    [robot]
    model = "p2de"                 # a protocol.robots model; default "p2de"
    start = [0.0, 0.0, 0.0]        # x_mm, y_mm, heading_deg; default origin

    [path]                         # optional: the reference the daemon is to follow
    kind = "circle"                # line | circle | sine | polyline | csv | plan
    center = [0.0, 2000.0]
    radius = 2000.0
    spacing_mm = 20.0              # default 20

    [[obstacles]]                  # any number
    kind = "circle"                # circle | box | polygon | wall
    center = [2000.0, 2000.0]
    radius = 150.0
    known = false                  # default true; false = unforeseen (not in the planner's map)
    name = "pillar"                # optional label; default "obstacles[<index>]"

Every error is a :class:`WorldError` whose message starts ``<file>: <table>.<field>:``.
"""

from __future__ import annotations

import math
import tomllib
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from protocol.robots import ROBOT_MODELS, RobotParams, robot_params
from sim.geometry import (
    Box,
    Circle,
    Point,
    Polygon,
    Shape,
    body_corners,
    polygon_intersects_shape,
    wall_polygon,
)


class WorldError(ValueError):
    """A world file that cannot be used; the message names the file, the table and the field."""


@dataclass(frozen=True, slots=True)
class RobotStart:
    """The robot model and its true starting pose."""

    model: str
    x_mm: float
    y_mm: float
    th_deg: float


@dataclass(frozen=True, slots=True)
class LinePath:
    """A straight segment from ``start_xy`` to ``end_xy`` (TOML ``from``, ``to``)."""

    start_xy: Point
    end_xy: Point
    spacing_mm: float = 20.0


@dataclass(frozen=True, slots=True)
class CirclePath:
    """A circular arc from polar angle ``start_deg``, sweeping ``sweep_deg`` (+ = CCW)."""

    center_xy: Point
    radius_mm: float
    start_deg: float = -90.0
    sweep_deg: float = 360.0
    spacing_mm: float = 20.0


@dataclass(frozen=True, slots=True)
class SinePath:
    """A sine wave along a line from ``start_xy`` in direction ``heading_deg``."""

    start_xy: Point
    heading_deg: float
    length_mm: float
    amplitude_mm: float
    wavelength_mm: float
    spacing_mm: float = 20.0


@dataclass(frozen=True, slots=True)
class PolylinePath:
    """Straight segments through ``points`` (at least two)."""

    points: tuple[Point, ...]
    spacing_mm: float = 20.0


@dataclass(frozen=True, slots=True)
class CsvPath:
    """A path read from CSV rows ``x_mm,y_mm[,alpha_rad]``; ``file`` is resolved relative to the
    world file. It is not parsed here: the controller's trajectory code reads it."""

    file: Path
    spacing_mm: float = 20.0


@dataclass(frozen=True, slots=True)
class PlanPath:
    """A path the planner is to find from the robot's start to ``goal_xy`` (known obstacles)."""

    goal_xy: Point
    spacing_mm: float = 20.0


PathSpec = LinePath | CirclePath | SinePath | PolylinePath | CsvPath | PlanPath


@dataclass(frozen=True, slots=True)
class Obstacle:
    """One obstacle: its shape, whether the planner knows it, its position in the file."""

    shape: Shape
    known: bool
    index: int
    name: str
    kind: str


@dataclass(frozen=True, slots=True)
class World:
    """A loaded world: robot start, optional reference path, obstacles, and where it came from."""

    robot: RobotStart
    path: PathSpec | None
    obstacles: tuple[Obstacle, ...]
    source: Path
    text: str

    def known_obstacles(self) -> tuple[Obstacle, ...]:
        """The obstacles on the planner's map."""
        return tuple(o for o in self.obstacles if o.known)

    def known_shapes(self) -> tuple[Shape, ...]:
        """The shapes of the obstacles on the planner's map (the envelope's known map)."""
        return tuple(o.shape for o in self.known_obstacles())

    def unforeseen_obstacles(self) -> tuple[Obstacle, ...]:
        """The obstacles only the emulated world has (``known = false``)."""
        return tuple(o for o in self.obstacles if not o.known)


# --- field readers: each names file, table and field in its error -------------------------


class _Table:
    """A TOML table being read: tracks which keys were used so unknown ones can be refused."""

    def __init__(self, source: Path, name: str, data: Any) -> None:
        self.source = source
        self.name = name
        if not isinstance(data, dict):
            raise self.error(None, f"must be a table, got {type(data).__name__}")
        self.data: dict[str, Any] = data
        self.used: set[str] = set()

    def error(self, field: str | None, message: str) -> WorldError:
        where = self.name if field is None else f"{self.name}.{field}"
        return WorldError(f"{self.source}: {where}: {message}")

    def check_keys(self, allowed: tuple[str, ...], what: str) -> None:
        """Refuse unknown keys before reading fields, so a typo is reported as itself."""
        for key in self.data:
            if key not in allowed:
                raise self.error(key, f"unknown key ({what} takes: {', '.join(allowed)})")

    def raw(self, field: str, default: Any = None, required: bool = True) -> Any:
        self.used.add(field)
        if field not in self.data:
            if required:
                raise self.error(field, "missing field")
            return default
        return self.data[field]

    def number(self, field: str, default: float | None = None) -> float:
        value = self.raw(field, default, required=default is None)
        return self._as_number(field, value)

    def _as_number(self, field: str, value: Any) -> float:
        # bool is an int subclass in Python; TOML true/false is not a coordinate.
        if isinstance(value, bool) or not isinstance(value, int | float):
            raise self.error(field, f"must be a number, got {value!r}")
        if not math.isfinite(value):
            raise self.error(field, f"must be finite, got {value!r}")
        return float(value)

    def positive(self, field: str, default: float | None = None) -> float:
        value = self.number(field, default)
        if value <= 0.0:
            raise self.error(field, f"must be > 0, got {value:g}")
        return value

    def vector(
        self, field: str, size: int, default: tuple[float, ...] | None = None
    ) -> tuple[float, ...]:
        value = self.raw(field, default, required=default is None)
        if not isinstance(value, list | tuple) or len(value) != size:
            raise self.error(field, f"must be a list of {size} numbers, got {value!r}")
        return tuple(self._as_number(f"{field}[{i}]", v) for i, v in enumerate(value))

    def point(self, field: str) -> Point:
        x, y = self.vector(field, 2)
        return (x, y)

    def points(self, field: str, minimum: int) -> tuple[Point, ...]:
        value = self.raw(field)
        if not isinstance(value, list) or len(value) < minimum:
            raise self.error(field, f"must be a list of at least {minimum} [x, y] points")
        out: list[Point] = []
        for i, p in enumerate(value):
            if not isinstance(p, list) or len(p) != 2:
                raise self.error(f"{field}[{i}]", f"must be [x, y], got {p!r}")
            out.append(
                (
                    self._as_number(f"{field}[{i}][0]", p[0]),
                    self._as_number(f"{field}[{i}][1]", p[1]),
                )
            )
        return tuple(out)

    def string(self, field: str, default: str | None = None) -> str:
        value = self.raw(field, default, required=default is None)
        if not isinstance(value, str):
            raise self.error(field, f"must be a string, got {value!r}")
        return value

    def boolean(self, field: str, default: bool) -> bool:
        value = self.raw(field, default, required=False)
        if not isinstance(value, bool):
            raise self.error(field, f"must be true or false, got {value!r}")
        return value

    def finish(self) -> None:
        unknown = sorted(set(self.data) - self.used)
        if unknown:
            raise self.error(unknown[0], "unknown key")


def _read_robot(table: _Table) -> RobotStart:
    table.check_keys(("model", "start"), "[robot]")
    model = table.string("model", "p2de")
    x, y, th = table.vector("start", 3, (0.0, 0.0, 0.0))
    table.finish()
    try:
        _robot_params(model)
    except ValueError:
        known = ", ".join(sorted(ROBOT_MODELS))
        raise table.error("model", f"unknown robot model {model!r}; known: {known}") from None
    return RobotStart(model, x, y, th)


def _read_line(t: _Table, spacing: float) -> PathSpec:
    start, end = t.point("from"), t.point("to")
    if start == end:
        raise t.error("to", "a line needs two distinct points")
    return LinePath(start, end, spacing)


def _read_circle(t: _Table, spacing: float) -> PathSpec:
    center, radius = t.point("center"), t.positive("radius")
    start_deg, sweep = t.number("start_deg", -90.0), t.number("sweep_deg", 360.0)
    if sweep == 0.0:
        raise t.error("sweep_deg", "must not be 0")
    return CirclePath(center, radius, start_deg, sweep, spacing)


def _read_sine(t: _Table, spacing: float) -> PathSpec:
    return SinePath(
        t.point("from"),
        t.number("heading_deg"),
        t.positive("length"),
        t.number("amplitude"),
        t.positive("wavelength"),
        spacing,
    )


def _read_polyline(t: _Table, spacing: float) -> PathSpec:
    points = t.points("points", 2)
    if all(p == points[0] for p in points):
        raise t.error("points", "a polyline needs two distinct points")
    return PolylinePath(points, spacing)


def _read_csv(t: _Table, spacing: float) -> PathSpec:
    name = t.string("file")
    path = (t.source.parent / name).resolve() if not Path(name).is_absolute() else Path(name)
    if not path.is_file():
        raise t.error("file", f"no such file {name!r} (relative to the world file)")
    return CsvPath(path, spacing)


def _read_plan(t: _Table, spacing: float) -> PathSpec:
    return PlanPath(t.point("goal"), spacing)


_PATH_READERS: dict[str, Callable[[_Table, float], PathSpec]] = {
    "line": _read_line,
    "circle": _read_circle,
    "sine": _read_sine,
    "polyline": _read_polyline,
    "csv": _read_csv,
    "plan": _read_plan,
}


_PATH_FIELDS: dict[str, tuple[str, ...]] = {
    "line": ("from", "to"),
    "circle": ("center", "radius", "start_deg", "sweep_deg"),
    "sine": ("from", "heading_deg", "length", "amplitude", "wavelength"),
    "polyline": ("points",),
    "csv": ("file",),
    "plan": ("goal",),
}

_OBSTACLE_FIELDS: dict[str, tuple[str, ...]] = {
    "circle": ("center", "radius"),
    "box": ("min", "max"),
    "polygon": ("points",),
    "wall": ("from", "to", "thickness"),
}


def _read_path(table: _Table) -> PathSpec:
    kind = table.string("kind")
    reader = _PATH_READERS.get(kind)
    if reader is None:
        raise table.error("kind", f"unknown path kind {kind!r}; one of {', '.join(_PATH_READERS)}")
    table.check_keys(("kind", *_PATH_FIELDS[kind], "spacing_mm"), f"a {kind} path")
    spacing = table.positive("spacing_mm", 20.0)
    spec = reader(table, spacing)
    table.finish()
    return spec


def _read_shape(t: _Table, kind: str) -> Shape:
    if kind == "circle":
        cx, cy = t.point("center")
        return Circle(cx, cy, t.positive("radius"))
    if kind == "box":
        (x0, y0), (x1, y1) = t.point("min"), t.point("max")
        if x0 >= x1 or y0 >= y1:
            raise t.error("max", f"must exceed min in x and y, got min {[x0, y0]} max {[x1, y1]}")
        return Box(x0, y0, x1, y1)
    if kind == "polygon":
        points = t.points("points", 3)
        if abs(_signed_area(points)) <= 0.0:
            raise t.error("points", "polygon has zero area")
        return Polygon(points)
    if kind == "wall":
        start, end = t.point("from"), t.point("to")
        if start == end:
            raise t.error("to", "wall has zero length")
        return wall_polygon(start, end, t.positive("thickness"))
    raise t.error("kind", f"unknown obstacle kind {kind!r}; one of circle, box, polygon, wall")


def _signed_area(points: tuple[Point, ...]) -> float:
    n = len(points)
    return 0.5 * sum(
        points[i][0] * points[(i + 1) % n][1] - points[(i + 1) % n][0] * points[i][1]
        for i in range(n)
    )


def _read_obstacle(table: _Table, index: int) -> Obstacle:
    kind = table.string("kind")
    if kind in _OBSTACLE_FIELDS:
        table.check_keys(("kind", *_OBSTACLE_FIELDS[kind], "known", "name"), f"a {kind}")
    shape = _read_shape(table, kind)
    known = table.boolean("known", True)
    name = table.string("name", table.name)
    table.finish()
    return Obstacle(shape, known, index, name, kind)


def _robot_params(model: str) -> RobotParams:
    return robot_params(model)


def parse_world(text: str, source: Path) -> World:
    """Parse world-file text; ``source`` names the file in errors and anchors ``csv`` paths."""
    try:
        data: Mapping[str, Any] = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise WorldError(f"{source}: invalid TOML: {exc}") from None
    for key in data:
        if key not in ("robot", "path", "obstacles"):
            raise WorldError(f"{source}: {key}: unknown table (expected robot, path, obstacles)")
    robot = _read_robot(_Table(source, "robot", data.get("robot", {})))
    path = _read_path(_Table(source, "path", data["path"])) if "path" in data else None
    raw_obstacles = data.get("obstacles", [])
    if not isinstance(raw_obstacles, list):
        raise WorldError(f"{source}: obstacles: must be an array of tables ([[obstacles]])")
    obstacles = tuple(
        _read_obstacle(_Table(source, f"obstacles[{i}]", o), i) for i, o in enumerate(raw_obstacles)
    )
    _check_start_free(source, robot, obstacles)
    return World(robot, path, obstacles, source, text)


def _check_start_free(source: Path, robot: RobotStart, obstacles: tuple[Obstacle, ...]) -> None:
    params = _robot_params(robot.model)
    corners = body_corners(
        robot.x_mm,
        robot.y_mm,
        math.radians(robot.th_deg),
        params.length_front_mm,
        params.length_rear_mm,
        params.width_mm,
    )
    for obstacle in obstacles:
        if polygon_intersects_shape(corners, obstacle.shape):
            table = f"obstacles[{obstacle.index}]"
            label = table if obstacle.name == table else f"{table} ({obstacle.name!r})"
            raise WorldError(
                f"{source}: robot.start: the robot body at {[robot.x_mm, robot.y_mm, robot.th_deg]}"
                f" starts inside {label}, a {obstacle.kind}"
            )


def load_world(path: str | Path) -> World:
    """Read and validate a world file; raises :class:`WorldError` (a ``ValueError``)."""
    source = Path(path)
    try:
        text = source.read_text(encoding="utf-8")
    except OSError as exc:
        raise WorldError(f"{source}: cannot read world file: {exc.strerror or exc}") from None
    except UnicodeDecodeError as exc:
        raise WorldError(f"{source}: not a UTF-8 text file (byte {exc.start}): a world file is "
                         "TOML text") from None
    return parse_world(text, source)
