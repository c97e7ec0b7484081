"""Reference trajectories G = {G_0 ... G_N}, G_i = (x_i, y_i, alpha_i) (paper eqs 1-2).

Every shape is sampled at a fixed arc-length spacing, alpha_i is the path's tangent direction,
and the result passes the continuity check (docs/controller.md, Public API): consecutive
points at most ``gap_factor x spacing`` apart, orientation changing at most ``max_turn_deg``
between samples, or is refused with an error naming the offending index. Polylines (and the
planner's paths) are rounded with circular fillets before sampling so that alpha stays continuous.
"""

from __future__ import annotations

import csv
import math
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import numpy.typing as npt

from pioneer_bridge.errors import PlanError

FloatArray = npt.NDArray[np.float64]
Point = tuple[float, float]


class TrajectoryError(PlanError):
    """A trajectory that cannot be used; the message names the index, file or line."""


def wrap_angle(a_rad: float) -> float:
    """Wrap an angle into (-pi, pi]."""
    w = math.fmod(a_rad + math.pi, 2.0 * math.pi)
    if w <= 0.0:
        w += 2.0 * math.pi
    return w - math.pi


def wrap_angles(a_rad: FloatArray) -> FloatArray:
    """Wrap an array of angles into (-pi, pi]."""
    return math.pi - np.mod(math.pi - a_rad, 2.0 * math.pi)


@dataclass(frozen=True, slots=True, eq=False)
class Trajectory:
    """Sampled reference: arrays x_mm, y_mm, alpha_rad (alpha wrapped into (-pi, pi])."""

    x_mm: FloatArray
    y_mm: FloatArray
    alpha_rad: FloatArray
    spacing_mm: float

    @property
    def n(self) -> int:
        """N, the index of the last point G_N."""
        return len(self.x_mm) - 1

    def point(self, i: int) -> tuple[float, float, float]:
        """G_i as (x_mm, y_mm, alpha_rad)."""
        return float(self.x_mm[i]), float(self.y_mm[i]), float(self.alpha_rad[i])

    def points(self) -> list[list[float]]:
        """[[x_mm, y_mm, alpha_rad], ...], the /pioneer/reference message's points."""
        return [
            [float(x), float(y), float(a)]
            for x, y, a in zip(self.x_mm, self.y_mm, self.alpha_rad, strict=True)
        ]

    def arc_mm(self) -> FloatArray:
        """The arc length of the sampled polyline from G_0 to each G_i, shape (N + 1,)."""
        steps = np.hypot(np.diff(self.x_mm), np.diff(self.y_mm))
        return np.concatenate([[0.0], np.cumsum(steps)])

    def length_mm(self) -> float:
        """Arc length of the sampled polyline."""
        return float(np.hypot(np.diff(self.x_mm), np.diff(self.y_mm)).sum())


def check_continuity(traj: Trajectory, gap_factor: float = 1.5, max_turn_deg: float = 15.0) -> None:
    """Refuse a trajectory with a position gap or an orientation jump (docs/controller.md)."""
    if len(traj.x_mm) < 2:
        raise TrajectoryError(f"a trajectory needs at least 2 points, got {len(traj.x_mm)}")
    for name, arr in (("x_mm", traj.x_mm), ("y_mm", traj.y_mm), ("alpha_rad", traj.alpha_rad)):
        bad = np.nonzero(~np.isfinite(arr))[0]
        if bad.size:
            raise TrajectoryError(f"point {int(bad[0])}: {name} is not finite")
    gaps = np.hypot(np.diff(traj.x_mm), np.diff(traj.y_mm))
    limit = gap_factor * traj.spacing_mm
    bad = np.nonzero(gaps > limit)[0]
    if bad.size:
        i = int(bad[0]) + 1
        raise TrajectoryError(
            f"point {i}: {gaps[i - 1]:.1f} mm from point {i - 1}, more than {limit:.1f} mm "
            f"({gap_factor} x spacing {traj.spacing_mm:g} mm)"
        )
    turns = np.abs(np.angle(np.exp(1j * np.diff(traj.alpha_rad))))
    bad = np.nonzero(turns > math.radians(max_turn_deg))[0]
    if bad.size:
        i = int(bad[0]) + 1
        raise TrajectoryError(
            f"point {i}: orientation jumps {math.degrees(turns[i - 1]):.1f} deg "
            f"from point {i - 1}, "
            f"more than {max_turn_deg:g} deg"
        )


def from_arrays(
    x_mm: Sequence[float] | FloatArray,
    y_mm: Sequence[float] | FloatArray,
    alpha_rad: Sequence[float] | FloatArray,
    spacing_mm: float,
    gap_factor: float = 1.5,
    max_turn_deg: float = 15.0,
) -> Trajectory:
    """A trajectory from given samples, checked for continuity."""
    x, y = np.asarray(x_mm, dtype=np.float64), np.asarray(y_mm, dtype=np.float64)
    a = wrap_angles(np.asarray(alpha_rad, dtype=np.float64))
    if not len(x) == len(y) == len(a):
        raise TrajectoryError(f"x, y, alpha lengths differ: {len(x)}, {len(y)}, {len(a)}")
    if spacing_mm <= 0:
        raise TrajectoryError(f"spacing_mm must be > 0, got {spacing_mm}")
    traj = Trajectory(x, y, a, float(spacing_mm))
    check_continuity(traj, gap_factor, max_turn_deg)
    return traj


def _resample(
    x: FloatArray, y: FloatArray, alpha_unwrapped: FloatArray, spacing_mm: float
) -> tuple[FloatArray, FloatArray, FloatArray]:
    """Resample a dense curve at a fixed arc-length spacing (the last point kept)."""
    s = np.concatenate([[0.0], np.cumsum(np.hypot(np.diff(x), np.diff(y)))])
    total = float(s[-1])
    if total <= 0.0:
        raise TrajectoryError("the path has zero length")
    n = max(1, math.ceil(total / spacing_mm - 1e-9))
    st = np.minimum(np.arange(n + 1) * spacing_mm, total)
    st[-1] = total
    return np.interp(st, s, x), np.interp(st, s, y), np.interp(st, s, alpha_unwrapped)


def _dense_step(spacing_mm: float) -> float:
    return spacing_mm / 8.0


def line_trajectory(
    start_xy: Point,
    end_xy: Point,
    spacing_mm: float,
    gap_factor: float = 1.5,
    max_turn_deg: float = 15.0,
) -> Trajectory:
    """A straight segment, alpha constant."""
    (x0, y0), (x1, y1) = start_xy, end_xy
    length = math.hypot(x1 - x0, y1 - y0)
    if length <= 0:
        raise TrajectoryError(f"line from {start_xy} to {end_xy} has zero length")
    n = max(1, math.ceil(length / spacing_mm - 1e-9))
    s = np.minimum(np.arange(n + 1) * spacing_mm, length) / length
    alpha = math.atan2(y1 - y0, x1 - x0)
    return from_arrays(
        x0 + s * (x1 - x0),
        y0 + s * (y1 - y0),
        np.full(n + 1, alpha),
        spacing_mm,
        gap_factor,
        max_turn_deg,
    )


def circle_trajectory(
    center_xy: Point,
    radius_mm: float,
    spacing_mm: float,
    start_deg: float = -90.0,
    sweep_deg: float = 360.0,
    gap_factor: float = 1.5,
    max_turn_deg: float = 15.0,
) -> Trajectory:
    """An arc from polar angle start_deg sweeping sweep_deg (+ = counter-clockwise)."""
    if radius_mm <= 0 or sweep_deg == 0:
        raise TrajectoryError(
            f"circle needs radius > 0 and sweep != 0, got {radius_mm}, {sweep_deg}"
        )
    length = radius_mm * math.radians(abs(sweep_deg))
    n = max(1, math.ceil(length / spacing_mm - 1e-9))
    s = np.minimum(np.arange(n + 1) * spacing_mm, length)
    sign = 1.0 if sweep_deg > 0 else -1.0
    phi = math.radians(start_deg) + sign * s / radius_mm
    x = center_xy[0] + radius_mm * np.cos(phi)
    y = center_xy[1] + radius_mm * np.sin(phi)
    return from_arrays(x, y, phi + sign * math.pi / 2.0, spacing_mm, gap_factor, max_turn_deg)


def sine_trajectory(
    start_xy: Point,
    heading_deg: float,
    length_mm: float,
    amplitude_mm: float,
    wavelength_mm: float,
    spacing_mm: float,
    gap_factor: float = 1.5,
    max_turn_deg: float = 15.0,
) -> Trajectory:
    """y' = A sin(2 pi u / wavelength) along a base line of length_mm in direction heading_deg."""
    if length_mm <= 0 or wavelength_mm <= 0:
        raise TrajectoryError(
            f"sine needs length and wavelength > 0, got {length_mm}, {wavelength_mm}"
        )
    h = math.radians(heading_deg)
    k = 2.0 * math.pi / wavelength_mm
    u = np.linspace(0.0, length_mm, max(2, math.ceil(length_mm / _dense_step(spacing_mm)) + 1))
    v = amplitude_mm * np.sin(k * u)
    slope = np.arctan(amplitude_mm * k * np.cos(k * u))
    x = start_xy[0] + u * math.cos(h) - v * math.sin(h)
    y = start_xy[1] + u * math.sin(h) + v * math.cos(h)
    xs, ys, al = _resample(x, y, h + slope, spacing_mm)
    return from_arrays(xs, ys, al, spacing_mm, gap_factor, max_turn_deg)


def min_fillet_radius_mm(spacing_mm: float, max_turn_deg: float) -> float:
    """The smallest corner radius whose arc, sampled every ``spacing_mm``, passes the check.

    Two samples ``spacing_mm`` apart on an arc of radius r differ in orientation by
    ``spacing_mm / r``. The sampler measures arc length along the chords of the dense curve
    (steps of at most ``spacing_mm / 8``, so at most ``max_turn / 8`` of arc each), which are
    shorter than the arc by the factor ``sin(d / 2) / (d / 2)``; the radius is raised by its
    inverse at the largest such step d.
    """
    turn = math.radians(max_turn_deg)
    half_step = turn / 16.0
    return spacing_mm / turn * (half_step / math.sin(half_step))


def distinct_points(points: Sequence[Point]) -> list[Point]:
    """The polyline without repeated consecutive points (closer than 1e-9 mm)."""
    pts = [points[0]] if points else []
    for q in points[1:]:
        if math.hypot(q[0] - pts[-1][0], q[1] - pts[-1][1]) > 1e-9:
            pts.append(q)
    return pts


@dataclass(frozen=True, slots=True)
class Corner:
    """The fillet at interior vertex ``index`` of a polyline (turn + = left, radians)."""

    index: int
    turn_rad: float
    tangent_mm: float  # from the vertex to where the arc meets each of its two segments

    @property
    def radius_mm(self) -> float:
        """The arc's radius: infinite where the path goes straight on, 0 where not rounded."""
        tan_half = math.tan(abs(self.turn_rad) / 2.0)
        if tan_half <= 1e-12:
            return math.inf
        return self.tangent_mm / tan_half if self.tangent_mm > 1e-9 else 0.0


def polyline_corners(points: Sequence[Point], fillet_mm: float) -> list[Corner]:
    """The fillet of every interior vertex of a polyline of distinct points.

    Each corner wants the tangent length ``fillet_mm x tan(turn / 2)``. The first and the last
    segment belong to their one corner whole; a segment between two corners that want more
    than its length is shared between them in proportion to what each wants, so a corner next
    to a vertex where the path goes (almost) straight on keeps the room it needs, and a vertex
    placed on a segment bounds the arc of the corner next to it.
    """
    p = np.asarray(points, dtype=np.float64)
    seg = np.diff(p, axis=0)
    seg_len = np.hypot(seg[:, 0], seg[:, 1])
    heading = np.arctan2(seg[:, 1], seg[:, 0])
    turns = [wrap_angle(float(heading[i + 1] - heading[i])) for i in range(len(seg) - 1)]
    for i, turn in enumerate(turns):
        if abs(abs(turn) - math.pi) < 1e-9:
            raise TrajectoryError(f"polyline point {i + 1}: the path reverses (180 deg corner)")
    want = [fillet_mm * math.tan(abs(t) / 2.0) for t in turns]

    def room(k: int, s: int) -> float:
        """The room for corner k (vertex k + 1) on its segment s (k or k + 1)."""
        other = k - 1 if s == k else k + 1  # the corner at the segment's other end
        length = float(seg_len[s])
        if other < 0 or other >= len(turns) or want[k] + want[other] <= length:
            return length
        return length * want[k] / (want[k] + want[other])

    return [
        Corner(k + 1, turns[k], min(want[k], room(k, k), room(k, k + 1)))
        for k in range(len(turns))
    ]


@dataclass(frozen=True, slots=True, eq=False)
class Arc:
    """The rounded corner of vertex ``corner.index``, sampled: from where it leaves the incoming
    segment (``start``, included) to where it joins the outgoing one (``end``, excluded); no
    points where the corner is not rounded (then both ends are the vertex)."""

    corner: Corner
    x_mm: FloatArray
    y_mm: FloatArray
    alpha_rad: FloatArray  # heading, relative to the incoming segment's
    start: FloatArray
    end: FloatArray


def corner_arcs(points: Sequence[Point], fillet_mm: float, step_mm: float) -> list[Arc]:
    """The arc of every interior vertex of a polyline of distinct points, a point at least every
    ``step_mm``: tangent to both segments, with the tangent length of `polyline_corners`."""
    p = np.asarray(points, dtype=np.float64)
    seg = np.diff(p, axis=0)
    unit = seg / np.hypot(seg[:, 0], seg[:, 1])[:, None]
    arcs: list[Arc] = []
    empty = np.zeros(0)
    for corner in polyline_corners(points, fillet_mm):
        v, turn, r = p[corner.index], corner.turn_rad, corner.radius_mm
        if not 0.0 < r < math.inf:
            arcs.append(Arc(corner, empty, empty, empty, v, v))
            continue
        u0 = unit[corner.index - 1]
        start = v - u0 * corner.tangent_mm
        sign = 1.0 if turn > 0 else -1.0
        center = start + np.array([-u0[1], u0[0]]) * sign * r
        m = max(1, math.ceil(r * abs(turn) / step_mm))
        phi0 = math.atan2(start[1] - center[1], start[0] - center[0])
        t = np.arange(m) / m
        phi = phi0 + turn * t
        end = center + r * np.array([math.cos(phi0 + turn), math.sin(phi0 + turn)])
        arcs.append(
            Arc(corner, center[0] + r * np.cos(phi), center[1] + r * np.sin(phi), turn * t,
                start, end)
        )
    return arcs


def _fillet_curve(
    points: Sequence[Point], fillet_mm: float, step_mm: float
) -> tuple[FloatArray, FloatArray, FloatArray]:
    """Dense (x, y, unwrapped alpha) of a polyline with its corners rounded (`corner_arcs`)."""
    pts = distinct_points(points)
    if len(pts) < 2:
        raise TrajectoryError("a polyline needs two distinct points")
    p = np.asarray(pts, dtype=np.float64)
    heading = np.arctan2(np.diff(p[:, 1]), np.diff(p[:, 0]))
    xs: list[FloatArray] = []
    ys: list[FloatArray] = []
    als: list[FloatArray] = []
    cur = p[0]
    unwrapped = float(heading[0])

    def line_to(end: FloatArray, alpha: float) -> None:
        m = max(1, math.ceil(float(np.hypot(*(end - cur))) / step_mm))
        t = np.arange(m) / m
        xs.append(cur[0] + t * (end[0] - cur[0]))
        ys.append(cur[1] + t * (end[1] - cur[1]))
        als.append(np.full(m, alpha))

    for arc in corner_arcs(pts, fillet_mm, step_mm):
        line_to(arc.start, unwrapped)
        xs.append(arc.x_mm)
        ys.append(arc.y_mm)
        als.append(unwrapped + arc.alpha_rad)
        unwrapped += arc.corner.turn_rad
        cur = arc.end
    line_to(p[-1], unwrapped)
    xs.append(p[-1:, 0])
    ys.append(p[-1:, 1])
    als.append(np.array([unwrapped]))
    return np.concatenate(xs), np.concatenate(ys), np.concatenate(als)


def polyline_trajectory(
    points: Sequence[Point],
    spacing_mm: float,
    fillet_mm: float = 300.0,
    gap_factor: float = 1.5,
    max_turn_deg: float = 15.0,
) -> Trajectory:
    """Straight segments through `points`, corners rounded with radius fillet_mm (less where the
    segments are short, `polyline_corners`), then sampled."""
    x, y, a = _fillet_curve(points, fillet_mm, _dense_step(spacing_mm))
    xs, ys, al = _resample(x, y, a, spacing_mm)
    return from_arrays(xs, ys, al, spacing_mm, gap_factor, max_turn_deg)


def read_csv_points(path: Path) -> tuple[list[Point], list[float] | None]:
    """Rows ``x_mm,y_mm[,alpha_rad]``; '#' comments, blank lines and one header row allowed.

    Errors name the file and the line. alpha is returned only when every row has it.
    """
    points: list[Point] = []
    alphas: list[float] = []
    widths: set[int] = set()
    try:
        text = path.read_text(encoding="utf-8")
    except UnicodeDecodeError as exc:
        raise TrajectoryError(f"{path}: not UTF-8 text (byte {exc.start})") from None
    except OSError as exc:
        raise TrajectoryError(f"{path}: cannot read: {exc}") from exc
    for lineno, row in enumerate(csv.reader(text.splitlines()), start=1):
        cells = [c.strip() for c in row]
        if not cells or not any(cells) or cells[0].startswith("#"):
            continue
        if not points and not widths and not _is_number(cells[0]):
            widths.add(-1)  # a header row
            continue
        if len(cells) not in (2, 3):
            raise TrajectoryError(
                f"{path}:{lineno}: expected x_mm,y_mm[,alpha_rad], got {len(cells)} fields"
            )
        try:
            values = [float(c) for c in cells]
        except ValueError:
            raise TrajectoryError(f"{path}:{lineno}: not a number in {','.join(cells)!r}") from None
        if not all(math.isfinite(v) for v in values):
            raise TrajectoryError(f"{path}:{lineno}: values must be finite")
        widths.add(len(cells))
        points.append((values[0], values[1]))
        if len(values) == 3:
            alphas.append(values[2])
    if len(points) < 2:
        raise TrajectoryError(f"{path}: needs at least 2 points, got {len(points)}")
    return points, (alphas if len(alphas) == len(points) else None)


def _is_number(text: str) -> bool:
    try:
        float(text)
    except ValueError:
        return False
    return True


def csv_trajectory(
    path: Path,
    spacing_mm: float,
    fillet_mm: float = 300.0,
    gap_factor: float = 1.5,
    max_turn_deg: float = 15.0,
) -> Trajectory:
    """A CSV path: with alpha on every row the samples are used as given (checked); without it
    the rows are a polyline (filleted and sampled)."""
    points, alphas = read_csv_points(path)
    try:
        if alphas is not None:
            xs, ys = zip(*points, strict=True)
            return from_arrays(xs, ys, alphas, spacing_mm, gap_factor, max_turn_deg)
        return polyline_trajectory(points, spacing_mm, fillet_mm, gap_factor, max_turn_deg)
    except TrajectoryError as exc:
        raise TrajectoryError(f"{path}: {exc}") from None
