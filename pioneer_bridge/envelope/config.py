"""The envelope's settings: one frozen dataclass, checked when it is built, and the parser of a
configuration file's ``[envelope]`` table.

Every problem names its key: ``EnvelopeConfig(margin_mm=-1)`` raises
``ValueError("EnvelopeConfig.margin_mm: must be >= 0, got -1")`` and
``parse_envelope({"margin_mm": -1}, "config.toml")`` raises
``ValueError("config.toml: [envelope] margin_mm: must be >= 0, got -1")``.

The deceleration defaults are the daemon's ``[limits]`` defaults (``pioneer_bridge.config.Limits``:
300 mm/s² and 100 deg/s², the CONFIG values of docs/p2os.md §9 that the emulator also reports);
the memory defaults follow ARIA's sonar device (``ArSonarDevice.cpp``: 3000 mm kept in the
cumulative buffer, readings closer than 50 mm to a new one replaced), with a shorter time.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, fields
from typing import Any

__all__ = ["EnvelopeConfig", "non_default", "parse_envelope"]


@dataclass(frozen=True, slots=True)
class EnvelopeConfig:
    """Settings of the sonar memory and the limiter (docs/envelope.md has the rules)."""

    #: False: the limiter passes every command through (the memory still records).
    enabled: bool = True
    #: The clearance (mm) the body keeps from every obstacle point over the predicted sweep.
    margin_mm: float = 100.0
    #: A remembered point is forgotten this long after it was seen (s).
    memory_s: float = 5.0
    #: ... or once the robot has driven this far since (mm of path, rotation on the spot is free).
    memory_travel_mm: float = 3000.0
    #: At most this many points; the oldest go first.
    memory_points: int = 500
    #: Hits farther than this from the transducer are not remembered (ARIA keeps 3000 mm).
    hit_range_mm: float = 3000.0
    #: A new hit replaces remembered points inside its beam closer to it than this (mm; ARIA:
    #: 50).
    merge_mm: float = 50.0
    #: Full width (deg) of a sonar's cone: an echo is placed on an arc across it, since the
    #: nearest surface may lie anywhere in the cone (30°: MobileSim's field of view,
    #: docs/p2os.md §6.3); 0 places it on the axis only, as ARIA does.
    beam_deg: float = 30.0
    #: Spacing (mm) of the points along that arc, at most; ...
    arc_step_mm: float = 25.0
    #: ... with at most this many points per echo (far echoes get a coarser arc).
    arc_points: int = 11
    #: An echo within this (mm) of a known obstacle's surface along a ray of its beam is that
    #: surface (`pioneer_bridge.envelope.knownmap`): its arc keeps only those rays' points, and
    #: the navigator may leave it out of avoidance; 0: the known map is not used.
    known_echo_mm: float = 80.0
    #: An echo that the known map does not explain is placed this much (mm) nearer its
    #: transducer than it read: the sonar's range error. Each new echo replaces the points of
    #: the last, so a robot that the limiter holds at the margin from a surface gains on it by
    #: every reading that came out long; 0: placed as read (docs/envelope.md, "Range error").
    range_error_mm: float = 0.0
    #: Full angle of the cone (deg) inside which a longer reading clears remembered points:
    #: the central half of the 30° beam, so a neighbour's cone edge does not clear a real point.
    clear_cone_deg: float = 15.0
    #: ... when the reading is longer than the point's distance by more than this (mm).
    clear_mm: float = 150.0
    #: A reading with no echo neither clears nor carves a point nearer its transducer than
    #: this (mm): a surface met at a grazing angle returns no echo (specular loss), and a point
    #: forgotten that near the body is soon a contact; 0: no echo clears like any reading ...
    no_echo_keep_mm: float = 500.0
    #: ... while the point is at most this old (s): an echo is believed over no echo for so
    #: long, then no echo clears it as any longer reading does.
    no_echo_keep_s: float = 1.0
    #: A new echo's arc leaves out the points that another sonar's reading of the last this
    #: many seconds saw through (``carve_mm`` short of its range), and later readings carve
    #: it the same way: the echo came from elsewhere in the beam; 0: arcs are kept whole.
    carve_s: float = 1.0
    #: ... inside this cone (full angle, deg) of that reading.
    carve_cone_deg: float = 30.0
    #: ... nearer its transducer than its range less this (mm).
    carve_mm: float = 40.0
    #: Translational deceleration the robot brakes with (mm/s², SETA with a negative argument).
    decel_mm_s2: float = 300.0
    #: Rotational deceleration (deg/s², SETRA negative).
    rot_decel_deg_s2: float = 100.0
    #: How long a command stays in force before the next cycle can change it (s): the SIP
    #: period, docs/p2os.md §7.
    hold_s: float = 0.1
    #: Largest motion of any body point between two poses of the predicted sweep (mm); the
    #: clearance between poses is bounded from the two ends and this step.
    sweep_step_mm: float = 25.0
    #: Back off after a forward command was stopped this many cycles in a row with the robot
    #: standing (`pioneer_bridge.envelope.backoff`); 0: never.
    backoff_after: int = 5
    #: ... straight back by this much (mm) ...
    backoff_mm: float = 100.0
    #: ... at this speed (mm/s).
    backoff_mm_s: float = 100.0

    def __post_init__(self) -> None:
        for f in fields(self):
            problem = _problem(f.name, getattr(self, f.name))
            if problem is not None:
                raise ValueError(f"EnvelopeConfig.{f.name}: {problem}")


# key -> (kind, lower bound, lower bound included, upper bound or None)
_RULES: dict[str, tuple[str, float, bool, float | None]] = {
    "margin_mm": ("number", 0.0, True, None),
    "memory_s": ("number", 0.0, False, None),
    "memory_travel_mm": ("number", 0.0, False, None),
    "memory_points": ("integer", 1.0, True, None),
    "hit_range_mm": ("number", 0.0, False, None),
    "merge_mm": ("number", 0.0, True, None),
    "beam_deg": ("number", 0.0, True, 180.0),
    "arc_step_mm": ("number", 0.0, False, None),
    "arc_points": ("integer", 1.0, True, None),
    "known_echo_mm": ("number", 0.0, True, None),
    "range_error_mm": ("number", 0.0, True, None),
    "clear_cone_deg": ("number", 0.0, True, 180.0),
    "clear_mm": ("number", 0.0, True, None),
    "no_echo_keep_mm": ("number", 0.0, True, None),
    "no_echo_keep_s": ("number", 0.0, True, None),
    "carve_s": ("number", 0.0, True, None),
    "carve_cone_deg": ("number", 0.0, True, 180.0),
    "carve_mm": ("number", 0.0, True, None),
    "decel_mm_s2": ("number", 0.0, False, None),
    "rot_decel_deg_s2": ("number", 0.0, False, None),
    "hold_s": ("number", 0.0, True, None),
    "sweep_step_mm": ("number", 0.0, False, None),
    "backoff_after": ("integer", 0.0, True, None),
    "backoff_mm": ("number", 0.0, False, None),
    "backoff_mm_s": ("number", 0.0, False, None),
}


_INTEGERS = frozenset(k for k, rule in _RULES.items() if rule[0] == "integer")


def _problem(key: str, value: Any) -> str | None:
    """What is wrong with ``value`` for ``key``, or None."""
    if key == "enabled":
        return None if isinstance(value, bool) else f"expected true or false, got {value!r}"
    kind, low, low_ok, high = _RULES[key]
    if isinstance(value, bool) or not isinstance(value, int | float):
        return f"expected a number, got {value!r}"
    if kind == "integer" and not isinstance(value, int):
        return f"expected an integer, got {value!r}"
    if not math.isfinite(value):
        return f"must be finite, got {value!r}"
    if value < low or (value == low and not low_ok):
        return f"must be {'>=' if low_ok else '>'} {low:g}, got {value!r}"
    if high is not None and value > high:
        return f"must be <= {high:g}, got {value!r}"
    return None


def non_default(config: Any) -> dict[str, Any]:
    """The fields of a settings dataclass (`EnvelopeConfig`, `DetourRules`) that differ from its
    defaults, with their values: the TOML table that reads back as ``config``."""
    default = type(config)()
    return {f.name: getattr(config, f.name) for f in fields(config)
            if getattr(config, f.name) != getattr(default, f.name)}


def parse_envelope(table: Mapping[str, Any], where: str) -> EnvelopeConfig:
    """An `EnvelopeConfig` from a parsed ``[envelope]`` TOML table; missing keys take defaults.

    ``where`` (usually the file name) starts every error message:
    ``ValueError("<where>: [envelope] <key>: <problem>")``, also for an unknown key.
    """
    known = [f.name for f in fields(EnvelopeConfig)]
    for key in table:
        if key not in known:
            raise ValueError(f"{where}: [envelope] {key}: unknown key (known: "
                             f"{', '.join(sorted(known))})")
    values: dict[str, Any] = {}
    for key, value in table.items():
        problem = _problem(key, value)
        if problem is not None:
            raise ValueError(f"{where}: [envelope] {key}: {problem}")
        values[key] = value if isinstance(value, bool) or key in _INTEGERS else float(value)
    return EnvelopeConfig(**values)
