"""Sonar memory: every echo becomes a world point, kept for a while after the sonar has turned away.

A Pioneer's front ring sees only what is ahead and beside it; once an obstacle is behind the
front sonars (or beside the rear corners, where a P2-DE has no transducer), only memory knows it
is there. ARIA keeps such a cumulative buffer (``ArSonarDevice.cpp``);
this module keeps one with the rules below. Pure: poses and times are arguments.

Recording. A reading (sonar index, range) taken at robot pose P hits an obstacle only when the
range is below the sonar's maximum (5000 mm, docs/p2os.md §6.3: no echo reads the maximum). The
transducer is P composed with the mount pose of that sonar (``RobotParams.sonar_poses``,
docs/p2os.md §6.2). A sonar reports the nearest echo anywhere in its cone, so the hit is placed
as an arc at the range across the beam (``beam_deg``, centred on the axis): points at most
``arc_step_mm`` apart, at most ``arc_points`` of them. The surface that echoed lies on that arc
(within half a step of a point); on the axis alone it could be r sin 15° off (78 mm at 300 mm),
and the limiter would guard a point where the surface is not. ``beam_deg`` = 0 places one point
on the axis, as ARIA does. Hits farther than ``hit_range_mm`` from the transducer are not kept
(3000 mm, as ARIA; a 30° cone is 1.6 m wide there, too vague to steer by). A new hit's points
replace remembered points within ``merge_mm`` of any of them that lie inside its beam, so a wall
seen for seconds stays one arc's worth of points, always the newest. A point outside the beam
stays even when it is that close to the arc's end: the echo says nothing of it, and it may be
the corner of a box whose side the arc lies on (replacing it too let a rear corner pass a box's
corner at 83 mm, ``random-1-117``).

Range error. A reading is the range plus the sonar's error, and a new echo's points replace the
last ones': a robot that the limiter holds at the margin from a surface (creeping round a box in
avoidance) may gain on it by every reading that came out long, and end nearer than the margin.
An echo that the known map does not explain can be placed ``range_error_mm`` nearer than it
read (the arc at range r - e; 0 by default, docs/envelope.md has what 5 mm costs); the reading
itself (`LatestReading.range_mm`, what clears and carves) keeps r. An explained echo is placed
on the known surface, which has no such error.

Carving. Each arc remembers which echo it came from. The echo came from some point of the arc,
not from all of them: a point of it that another sonar's reading saw through (inside that
reading's ``carve_cone_deg``, nearer the transducer than its range less ``carve_mm``) is left
out, when the arc is made (readings of the last ``carve_s``) and whenever a later reading sees
through part of it. An arc is never emptied this way: if every point of it is seen through, it
is kept whole (the readings disagree; the memory keeps the echo).

Known obstacles. With the world's known map (`pioneer_bridge.envelope.knownmap`), an echo the
map explains (a ray of the arc meets a known surface at the echo's range, within
``known_echo_mm``) keeps only the arc points on such rays, each placed where its ray meets the
known surface (all moved nearer by as much as the echo is nearer than the surface's nearest
ray, never farther): a known obstacle is remembered where it is, and neither its edges nor the
arc's bulge in front of a round one reach into a passage beside it. Other echoes keep the whole
arc.

Clearing ("seen through"). A newer reading, hit or not, clears every remembered point inside the
central ``clear_cone_deg`` of its beam that lies nearer the transducer than the reading minus
``clear_mm``: the sound went past where the point was and came back from farther (or not at
all), so nothing is there now. Only the central part of the 30° beam clears, so a neighbour's
overlapping cone edge does not erase an obstacle it merely grazed.

No echo near the body. A surface met at a grazing angle returns no echo (specular loss): the
edges of a wedge pointing at the robot can stay silent to every sonar while the body closes on
them. So a reading with no echo at all neither clears nor carves a point nearer its transducer
than ``no_echo_keep_mm`` while that point is at most ``no_echo_keep_s`` old; a longer echo
still clears it (the sound came back from beyond), and after that time no echo clears it too,
so arcs spread into free space near the body do not block it for their whole life.

Decay. A point is forgotten ``memory_s`` after it was recorded, or once the robot has driven
``memory_travel_mm`` since (odometry path length; turning on the spot adds nothing), whichever
comes first; beyond ``memory_points`` the oldest go. Time bounds what an unseen moving obstacle
can do to the map; travel bounds the odometry drift accumulated between the point and the robot.

Bad readings (an index the model does not have, a range that is negative or not finite) are
skipped and counted in `SonarMemory.rejected`, never raised: they come from the robot.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Sequence
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from pioneer_bridge.envelope.body import PoseLike
from pioneer_bridge.envelope.config import EnvelopeConfig
from pioneer_bridge.envelope.knownmap import KnownMap
from protocol import SonarPose

__all__ = ["LatestReading", "SonarMemory"]

FloatArray = npt.NDArray[np.float64]


@dataclass(frozen=True, slots=True)
class LatestReading:
    """The newest reading of one sonar, with where its transducer was when it fired."""

    index: int
    range_mm: float
    t_s: float
    #: The transducer's world position and axis at firing time.
    origin_x_mm: float
    origin_y_mm: float
    heading_rad: float
    #: Where the transducer looks on the body (deg, + = left; docs/p2os.md §6.2).
    mount_th_deg: float
    #: The far end of the range: the echo (a hit) or as far as the sonar saw free.
    end_x_mm: float
    end_y_mm: float
    #: The known map explains this echo (`pioneer_bridge.envelope.knownmap`): a hit at the
    #: range of a known obstacle's surface in the beam. False for no echo, or without a map.
    explained: bool = False


class SonarMemory:
    """World points of recent sonar echoes, with time, travel and seen-through clearing."""

    def __init__(self, sonar_poses: Sequence[SonarPose], config: EnvelopeConfig | None = None,
                 *, max_range_mm: float = 5000.0, known: KnownMap | None = None) -> None:
        if not max_range_mm > 0.0:
            raise ValueError(f"max_range_mm must be > 0, got {max_range_mm!r}")
        self.config = config if config is not None else EnvelopeConfig()
        #: The known obstacles, to narrow the arcs of the echoes they explain (None: no map).
        self.known = known if known is not None and len(known) else None
        self.sonar_poses = tuple(sonar_poses)
        self.max_range_mm = float(max_range_mm)
        self.rejected = 0
        self._clear_cos = math.cos(math.radians(self.config.clear_cone_deg) / 2.0)
        self._carve_cos = math.cos(math.radians(self.config.carve_cone_deg) / 2.0)
        # The beam whose points a new echo replaces, a degree wider than the beam, so that the
        # arc's own end points (on the edge) count as inside it whatever the rounding; beam 0
        # (the axis only): an echo replaces what is near it anywhere.
        self._beam_cos = (math.cos(math.radians(self.config.beam_deg / 2.0 + 1.0))
                          if self.config.beam_deg > 0.0 else -1.0)
        self.clear()

    def clear(self) -> None:
        """Forget every point and reading (the travel odometer restarts too)."""
        self._xy: FloatArray = np.zeros((0, 2))
        self._t: FloatArray = np.zeros(0)
        self._odo: FloatArray = np.zeros(0)
        self._arc: npt.NDArray[np.int64] = np.zeros(0, dtype=np.int64)  # the echo of each point
        self._arcs_made = 0
        self._latest: list[LatestReading | None] = [None] * len(self.sonar_poses)
        self._last_xy: tuple[float, float] | None = None
        self.travel_mm = 0.0

    def __len__(self) -> int:
        return int(self._t.shape[0])

    @property
    def points(self) -> FloatArray:
        """The remembered points, world frame, shape (N, 2), oldest first (read-only)."""
        view = self._xy.view()
        view.flags.writeable = False
        return view

    @property
    def latest(self) -> tuple[LatestReading | None, ...]:
        """The newest reading of each sonar (None: none since the last `clear`)."""
        return tuple(self._latest)

    def observe(self, readings: Iterable[tuple[int, float]], pose: PoseLike, t_s: float) -> None:
        """Record ``(sonar index, range mm)`` readings fired at ``pose`` and time ``t_s``, clear
        what they see through, then apply the decay rules (`forget`) at that pose and time."""
        self._move_to(pose)
        good: list[tuple[int, float]] = []
        for index, range_mm in readings:
            r = float(range_mm)
            if not (0 <= index < len(self.sonar_poses)) or not math.isfinite(r) or r < 0.0:
                self.rejected += 1
                continue
            good.append((index, min(r, self.max_range_mm)))
        if good:
            self._record(good, pose, t_s)
        self._decay(t_s)

    def forget(self, pose: PoseLike, t_s: float) -> None:
        """Apply the decay rules for the robot at ``pose`` at time ``t_s`` (no new readings)."""
        self._move_to(pose)
        self._decay(t_s)

    # -- internals ---------------------------------------------------------------------------

    def _move_to(self, pose: PoseLike) -> None:
        xy = (float(pose.x_mm), float(pose.y_mm))
        if self._last_xy is not None:
            self.travel_mm += math.hypot(xy[0] - self._last_xy[0], xy[1] - self._last_xy[1])
        self._last_xy = xy

    def _record(self, good: list[tuple[int, float]], pose: PoseLike, t_s: float) -> None:
        # A SIP carries two or three readings (docs/p2os.md §6.3): plain floats for those, numpy
        # only across the remembered points.
        c, s = math.cos(pose.th_rad), math.sin(pose.th_rad)
        fired: list[LatestReading] = []
        arcs: list[tuple[int, FloatArray]] = []
        for i, r in good:
            m = self.sonar_poses[i]
            ox, oy = pose.x_mm + c * m.x_mm - s * m.y_mm, pose.y_mm + s * m.x_mm + c * m.y_mm
            heading = pose.th_rad + math.radians(m.th_deg)
            hit = r < self.max_range_mm and r <= self.config.hit_range_mm
            angles = self._arc_angles(heading, r) if hit else np.zeros(0)
            # An echo the known map explains is placed on the known surface instead (below).
            radii = np.full(angles.shape[0], max(r - self.config.range_error_mm, 0.0))
            explained = False
            if self.known is not None and hit:
                on_map, on_surface = self.known.place_echo(ox, oy, angles, r)
                explained = bool(on_map.any())
                if explained:
                    angles, radii = angles[on_map], on_surface
            if hit:
                arcs.append((i, np.column_stack((ox + radii * np.cos(angles),
                                                 oy + radii * np.sin(angles)))))
            reading = LatestReading(i, r, float(t_s), ox, oy, heading, m.th_deg,
                                    ox + r * math.cos(heading), oy + r * math.sin(heading),
                                    explained)
            self._latest[i] = reading
            fired.append(reading)
        age = float(t_s) - self._t
        keep = ~self._seen_through(self._xy, fired, age_s=age) & ~self._narrowed(fired, age)
        carved = [(i, self._carve(i, arc, t_s)) for i, arc in arcs]
        if self._t.size and self.config.merge_mm > 0.0:
            for i, arc in carved:
                keep &= ~self._replaced(arc, self._latest[i])
        new = np.concatenate([arc for _, arc in carved]) if carved else np.zeros((0, 2))
        self._xy = np.concatenate((self._xy[keep], new))
        self._t = np.concatenate((self._t[keep], np.full(len(new), float(t_s))))
        self._odo = np.concatenate((self._odo[keep], np.full(len(new), self.travel_mm)))
        ids = self._arcs_made + np.repeat(np.arange(len(carved), dtype=np.int64),
                                          [len(arc) for _, arc in carved])
        self._arcs_made += len(carved)
        self._arc = np.concatenate((self._arc[keep], ids))

    def _narrowed(self, fired: Sequence[LatestReading],
                  age_s: FloatArray) -> npt.NDArray[np.bool_]:
        """Which remembered points the new ``fired`` readings carve away from their echoes'
        arcs: inside a reading's carving cone, short of its range by ``carve_mm``, while other
        points of the same arc are not (the echo came from one of those); an arc that every
        such reading sees through is kept whole, as when it was made."""
        if self.config.carve_s <= 0.0 or not self._t.size:
            return np.zeros(self._t.shape[0], dtype=bool)
        through = self._seen_through(self._xy, fired, True, age_s)
        if not through.any():
            return through
        _, arc_of = np.unique(self._arc, return_inverse=True)
        left = np.bincount(arc_of, weights=~through) > 0
        return np.asarray(through & left[arc_of], dtype=bool)

    def _replaced(self, arc: FloatArray, reading: LatestReading | None) -> npt.NDArray[np.bool_]:
        """Which remembered points a new echo's ``arc`` replaces: those within ``merge_mm`` of
        one of its points and inside the beam of the ``reading`` that made it. A point outside
        the beam (the corner of a box beside the arc's end) is something this echo did not
        look at, and stays."""
        xy = self._xy
        if reading is None or not arc.shape[0]:
            return np.zeros(xy.shape[0], dtype=bool)
        dx = xy[:, 0, None] - arc[:, 0]
        dy = xy[:, 1, None] - arc[:, 1]
        near = np.logical_or.reduce(dx * dx + dy * dy < self.config.merge_mm ** 2, axis=1)
        _, inside = _in_cones(xy, [reading], self._beam_cos)
        return np.asarray(near & inside[:, 0], dtype=bool)

    def _arc_angles(self, heading_rad: float, range_mm: float) -> FloatArray:
        """The directions of an echo's points: the arc at its range across the beam, centred
        on the axis, at most ``arc_step_mm`` apart up to ``arc_points`` points (the axis alone
        with no beam)."""
        cfg = self.config
        half = math.radians(cfg.beam_deg) / 2.0
        side = min(math.ceil(range_mm * half / cfg.arc_step_mm), (cfg.arc_points - 1) // 2)
        if side <= 0:
            return np.array([heading_rad])
        return heading_rad + np.linspace(-half, half, 2 * side + 1)

    def _carve(self, index: int, arc: FloatArray, t_s: float) -> FloatArray:
        """The arc of sonar ``index`` without the points that another sonar's reading of the
        last ``carve_s`` saw through (the echo came from elsewhere in the beam); all of it if
        that would leave none."""
        if self.config.carve_s <= 0.0:
            return arc
        others = [r for r in self._latest
                  if r is not None and r.index != index and t_s - r.t_s <= self.config.carve_s]
        if not others:
            return arc
        through = self._seen_through(arc, others, True)
        return arc if through.all() else arc[~through]

    def _seen_through(self, xy: FloatArray, readings: Sequence[LatestReading],
                      carving: bool = False,
                      age_s: FloatArray | None = None) -> npt.NDArray[np.bool_]:
        """Which points (N, 2) lie inside the clearing cone (``carving``: the carving cone) of
        one of ``readings``, nearer its transducer than its range less ``clear_mm`` (carving:
        ``carve_mm``). A reading with no echo sees nothing through within ``no_echo_keep_mm``
        of its transducer among points at most ``no_echo_keep_s`` old (``age_s``, (N,); None:
        all that young)."""
        if not xy.shape[0] or not readings:
            return np.zeros(xy.shape[0], dtype=bool)
        cfg = self.config
        dist, inside = _in_cones(xy, readings, self._carve_cos if carving else self._clear_cos)
        ranges = np.array([f.range_mm for f in readings])
        through = (dist < ranges - (cfg.carve_mm if carving else cfg.clear_mm)) & inside
        if cfg.no_echo_keep_mm > 0.0:
            # No echo may be a surface met at a grazing angle (specular loss), not free space.
            young = (np.ones(xy.shape[0], dtype=bool) if age_s is None
                     else age_s <= cfg.no_echo_keep_s)
            kept = young[:, None] & (ranges >= self.max_range_mm) & (dist < cfg.no_echo_keep_mm)
            through &= ~kept
        return np.asarray(np.logical_or.reduce(through, axis=1), dtype=bool)

    def _decay(self, t_s: float) -> None:
        cfg = self.config
        keep = ((t_s - self._t) <= cfg.memory_s) & ((self.travel_mm - self._odo)
                                                     <= cfg.memory_travel_mm)
        if not np.logical_and.reduce(keep):
            self._xy, self._t, self._odo = self._xy[keep], self._t[keep], self._odo[keep]
            self._arc = self._arc[keep]
        extra = self._t.size - cfg.memory_points
        if extra > 0:
            self._xy, self._t, self._odo = self._xy[extra:], self._t[extra:], self._odo[extra:]
            self._arc = self._arc[extra:]


def _in_cones(xy: FloatArray, readings: Sequence[LatestReading],
              cos_half: float) -> tuple[FloatArray, npt.NDArray[np.bool_]]:
    """For points (N, 2) and readings (M): each point's distance from each reading's transducer
    and whether it lies inside that reading's cone (the angle off the axis at most the half
    angle whose cosine is ``cos_half``), both (N, M)."""
    ox = np.array([f.origin_x_mm for f in readings])
    oy = np.array([f.origin_y_mm for f in readings])
    ux = np.array([math.cos(f.heading_rad) for f in readings])
    uy = np.array([math.sin(f.heading_rad) for f in readings])
    dx = xy[:, 0, None] - ox
    dy = xy[:, 1, None] - oy
    dist = np.sqrt(dx * dx + dy * dy)
    return dist, dx * ux + dy * uy >= dist * cos_half
