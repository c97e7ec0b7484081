"""Reading a run back: the cycles, every path the run was given, its obstacles and events, and
the emulator's true contacts from a truth log.

Reading is forgiving: a log without a footer (a crash, or a file still being written) is
recovered in memory first (recover.py). A run that rotated into several files is read from all
of them, in order. Cycles are `CycleRecord` objects, read with `CycleRecord.from_json`.

Paths: ``/pioneer/reference`` is written at the start and again at every change of path
(``ctl path``, ``ctl goto``); cycles logged after a change followed the new path. The
obstacles of a path are the last ``/pioneer/obstacles`` written before the next change.

Time: a cycle's ``t_s`` is on the clock of whoever ran the cycle (the daemon's host clock, which
a ``pioneer-sim --speed 10`` run outpaces tenfold). Robot time is the cycle counter times the
SIP period (docs/p2os.md §7); ``t_s`` is used instead when it agrees with that to within half a
period at every cycle (the benchmark, a real robot), since it also counts lost SIPs.
"""

from __future__ import annotations

import io
import json
import math
import os
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from pioneer_bridge.logs.channels import LogObstacle, obstacles_from_world
from pioneer_bridge.logs.record import CycleRecord
from pioneer_bridge.logs.recover import has_footer, recover_bytes

#: The SIP period when the robot model is not known (docs/p2os.md §7).
DEFAULT_SIP_PERIOD_S = 0.1
#: The topic of `pioneer-sim --truth-log` (sim/truth.py writes it); a name, not an import, so
#: that reading a truth log loads nothing of the emulator beyond the shared world model.
TRUTH_TOPIC = "/sim/truth"
ROBOT_TIME_LABEL = "robot time (s)"
HOST_TIME_LABEL = "t_s as logged (s): no cycle counter, so not known to be robot time"

Point = tuple[float, float, float]


class PlotError(ValueError):
    """The log cannot be read or plotted (names the file and what is wrong)."""


@dataclass(frozen=True, slots=True)
class PathChange:
    """A new path given during the run: from ``log_ns`` on, the cycles follow ``reference``."""

    log_ns: int
    reference: tuple[Point, ...]
    obstacles: tuple[LogObstacle, ...] | None = None  # None: the previous path's


@dataclass(frozen=True, slots=True)
class PathSpan:
    """One path of a run and the cycles ``[first, end)`` that followed it."""

    index: int
    reference: tuple[Point, ...]
    obstacles: tuple[LogObstacle, ...]
    first: int
    end: int


@dataclass(frozen=True, slots=True)
class RunData:
    """What a plot needs from a run.

    ``reference`` and ``obstacles`` are the first path's (the only one for most runs);
    ``changes`` are the later ones. ``cycle_log_ns`` holds each cycle's MCAP log time (empty
    when the run did not come from a log: then there can be no later paths).
    """

    source: str
    cycles: tuple[CycleRecord, ...]
    reference: tuple[Point, ...] = ()
    obstacles: tuple[LogObstacle, ...] = ()
    world_name: str | None = None
    world_text: str | None = None
    robot_model: str | None = None
    recovered: bool = False
    events: tuple[tuple[int, str], ...] = field(default=())
    cycle_log_ns: tuple[int, ...] = ()
    changes: tuple[PathChange, ...] = ()

    def __post_init__(self) -> None:
        if self.changes and len(self.cycle_log_ns) != len(self.cycles):
            raise ValueError("RunData: path changes need the log time of every cycle")

    def paths(self) -> tuple[PathSpan, ...]:
        """Every path of the run with the cycles that followed it, in order."""
        log_ns = np.asarray(self.cycle_log_ns, dtype=np.int64)
        starts = [int(np.searchsorted(log_ns, c.log_ns, side="left")) for c in self.changes]
        bounds = [0, *starts, len(self.cycles)]
        spans = [PathSpan(0, self.reference, self.obstacles, bounds[0], bounds[1])]
        obstacles = self.obstacles
        for i, change in enumerate(self.changes, 1):
            obstacles = change.obstacles if change.obstacles is not None else obstacles
            spans.append(PathSpan(i, change.reference, obstacles, bounds[i], bounds[i + 1]))
        return tuple(spans)

    def sip_period_s(self) -> float:
        """The robot's SIP period (protocol.robots), else the P2OS default."""
        if self.robot_model:
            try:
                from protocol.robots import robot_params

                return robot_params(self.robot_model).config_sip_cycle_ms / 1000.0
            except (ImportError, ValueError, KeyError):
                pass
        return DEFAULT_SIP_PERIOD_S

    def robot_time_s(self) -> tuple[np.ndarray, str]:
        """Each cycle's time for a plot's axis, and the axis label that says what it is.

        The daemon's robot clock (``robot_t_s``: SIP periods, lost SIPs counted) where every
        record has it; before it was logged, the cycle counter times the SIP period, which
        leaves lost SIPs out, or the host clock ``t_s`` where that agrees with the counter."""
        n = len(self.cycles)
        robot = np.array([np.nan if c.robot_t_s is None else c.robot_t_s for c in self.cycles],
                         dtype=float)
        if n and np.all(np.isfinite(robot)) and np.all(np.diff(robot) >= 0):
            return robot, ROBOT_TIME_LABEL
        t_s = np.array([c.t_s for c in self.cycles], dtype=float)
        counter = np.array([c.cycle for c in self.cycles], dtype=float)
        if n < 2:
            return t_s, ROBOT_TIME_LABEL
        if not np.all(np.diff(counter) > 0):
            return t_s, HOST_TIME_LABEL  # a log from before the cycle counter
        period = self.sip_period_s()
        from_counter = counter * period
        drift = (t_s - t_s[0]) - (from_counter - from_counter[0])
        if np.all(np.abs(drift) <= period / 2):
            return t_s, ROBOT_TIME_LABEL
        return from_counter, ROBOT_TIME_LABEL


@dataclass(frozen=True, slots=True)
class TruthContact:
    """The start of a contact in the emulator's truth log: where the robot really touched."""

    t_s: float  # simulated time since the emulator started
    x_mm: float
    y_mm: float
    obstacle: str | None


def _read_bytes(path: Path) -> tuple[bytes, bool]:
    """The file's bytes, recovered in memory when it has no footer; and whether it was."""
    try:
        data = path.read_bytes()
    except OSError as exc:
        raise PlotError(f"{path}: cannot read the log ({exc.strerror})") from exc
    if has_footer(path):
        return data, False
    try:
        return recover_bytes(data)[0], True
    except ValueError as exc:
        raise PlotError(f"{path}: {exc}") from None


def is_run_log(path: str | os.PathLike[str]) -> bool:
    """True when ``path`` is an MCAP file with a ``/pioneer/cycle`` channel (a run log, not
    e.g. the emulator's truth log)."""
    from mcap.reader import make_reader

    src = Path(path)
    try:
        data, _ = _read_bytes(src)
        summary = make_reader(io.BytesIO(data)).get_summary()
    except Exception:  # noqa: BLE001 - anything unreadable is not a run log to plot
        return False
    return summary is not None and any(
        c.topic == "/pioneer/cycle" for c in summary.channels.values()
    )


def load_run(paths: str | os.PathLike[str] | Sequence[str | os.PathLike[str]]) -> RunData:
    """Read a run log, or the files of one rotated run in order (each recovered if unfinished)."""
    from mcap.reader import make_reader

    files = [Path(paths)] if isinstance(paths, str | os.PathLike) else [Path(p) for p in paths]
    if not files:
        raise PlotError("no log file given")
    cycles: list[CycleRecord] = []
    cycle_ns: list[int] = []
    references: list[tuple[int, tuple[Point, ...]]] = []
    obstacle_sets: list[tuple[int, tuple[LogObstacle, ...]]] = []
    events: list[tuple[int, str]] = []
    world_name = world_text = robot_model = None
    recovered = False
    topics = ["/pioneer/cycle", "/pioneer/reference", "/pioneer/obstacles", "/pioneer/log"]
    for src in files:
        data, was_recovered = _read_bytes(src)
        recovered = recovered or was_recovered
        reader = make_reader(io.BytesIO(data))
        messages = reader.iter_messages(topics=topics, log_time_order=True)
        for _schema, channel, message in messages:
            try:
                body = json.loads(message.data)
                if channel.topic == "/pioneer/cycle":
                    cycles.append(CycleRecord.from_json(body))
                    cycle_ns.append(message.log_time)
                elif channel.topic == "/pioneer/reference":
                    ref = tuple((float(p[0]), float(p[1]), float(p[2])) for p in body["points"])
                    references.append((message.log_time, ref))
                elif channel.topic == "/pioneer/obstacles":
                    obs = tuple(LogObstacle.from_json(o) for o in body["obstacles"])
                    obstacle_sets.append((message.log_time, obs))
                else:
                    events.append((message.log_time, str(body.get("message", ""))))
            except (ValueError, KeyError, TypeError, IndexError) as exc:
                raise PlotError(
                    f"{src}: a {channel.topic} message at log time {message.log_time} ns "
                    f"cannot be read ({exc})"
                ) from None
        if world_text is None:
            for attachment in reader.iter_attachments():
                if attachment.name.endswith(".toml"):
                    world_name = attachment.name
                    world_text = attachment.data.decode("utf-8", "replace")
                    break
        for metadata in reader.iter_metadata():
            if metadata.name == "pioneer-bridge" and metadata.metadata.get("robot_model"):
                robot_model = robot_model or metadata.metadata["robot_model"]
    world = _load_world_text(world_name, world_text, files[0]) if world_text else None
    if robot_model is None and world is not None:
        robot_model = getattr(getattr(world, "robot", None), "model", None)
    world_obstacles = tuple(obstacles_from_world(world)) if world is not None else ()
    first_ref, first_obs, changes = _paths(references, obstacle_sets, world_obstacles)
    return RunData(
        source=str(files[0]),
        cycles=tuple(cycles),
        reference=first_ref,
        obstacles=first_obs,
        world_name=world_name,
        world_text=world_text,
        robot_model=robot_model,
        recovered=recovered,
        events=tuple(events),
        cycle_log_ns=tuple(cycle_ns),
        changes=changes,
    )


def _paths(
    references: Sequence[tuple[int, tuple[Point, ...]]],
    obstacle_sets: Sequence[tuple[int, tuple[LogObstacle, ...]]],
    world_obstacles: tuple[LogObstacle, ...],
) -> tuple[tuple[Point, ...], tuple[LogObstacle, ...], tuple[PathChange, ...]]:
    """The first path and the later changes, from the logged references and obstacle sets."""
    # A rotated run writes its statics again at the top of every file: not a change.
    distinct: list[tuple[int, tuple[Point, ...]]] = []
    for t_ns, ref in references:
        if not distinct or distinct[-1][1] != ref:
            distinct.append((t_ns, ref))
    if not distinct:
        distinct = [(-1, ())]
    ends = [t for t, _ in distinct[1:]] + [math.inf]

    def obstacles_until(end: float) -> tuple[LogObstacle, ...] | None:
        before = [obs for t_ns, obs in obstacle_sets if t_ns < end]
        return before[-1] if before else None

    first_obs = obstacles_until(ends[0])
    changes = tuple(
        PathChange(t_ns, ref, obstacles_until(end))
        for (t_ns, ref), end in zip(distinct[1:], ends[1:], strict=True)
    )
    return distinct[0][1], first_obs if first_obs is not None else world_obstacles, changes


def _load_world_text(name: str | None, text: str, log: Path) -> Any:
    """Parse an attached world file with ``sim.world`` (None when it cannot be read here)."""
    try:
        from sim.world import parse_world
    except ImportError:
        return None
    try:
        # The source is named after the log, so an error says where the world came from.
        return parse_world(text, log.with_name(name or "world.toml"))
    except (ValueError, OSError):
        # e.g. a CSV path relative to the original world file: the log's own channels still
        # give the reference, so the plot goes on without the world's obstacles.
        return None


def load_truth_contacts(path: str | os.PathLike[str]) -> tuple[TruthContact, ...]:
    """Every contact that begins in an emulator truth log (``pioneer-sim --truth-log``)."""
    from mcap.reader import make_reader

    src = Path(path)
    data, _ = _read_bytes(src)
    reader = make_reader(io.BytesIO(data))
    summary = reader.get_summary()
    if summary is None or not any(c.topic == TRUTH_TOPIC for c in summary.channels.values()):
        raise PlotError(f"{src}: not an emulator truth log (no {TRUTH_TOPIC} channel)")
    contacts: list[TruthContact] = []
    touching = False
    for _schema, _channel, message in reader.iter_messages(topics=[TRUTH_TOPIC]):
        try:
            sample = json.loads(message.data)
            contact = bool(sample["contact"])
            if contact and not touching:
                contacts.append(
                    TruthContact(
                        float(sample["t_s"]),
                        float(sample["x_mm"]),
                        float(sample["y_mm"]),
                        sample.get("contact_obstacle"),
                    )
                )
        except (ValueError, KeyError, TypeError) as exc:
            raise PlotError(f"{src}: a {TRUTH_TOPIC} sample cannot be read ({exc})") from None
        touching = contact
    return tuple(contacts)
