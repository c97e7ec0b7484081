"""The ``/pioneer/cycle`` record: one control cycle, as the daemon and the benchmark log it.

One definition for everyone: the control cycle builds a `CycleRecord`, the run log writes it
(`CycleRecord.as_json`), and the plotter, the metrics and the exporters read it back
(`CycleRecord.from_json`). `CYCLE_FIELDS` and `CYCLE_SCHEMA` (JSON Schema, shipped in every log)
are derived from the one table below, so they cannot drift apart.

Logs written before a field existed still load: a field missing from a message reads as its
default (None), and unknown extra keys are an error naming them.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

from pioneer_bridge.control.types import Mode


@dataclass(frozen=True, slots=True)
class CycleRecord:
    """One control cycle (one SIP). Units are in the names; None = not known this cycle."""

    t_s: float  # seconds since the run's first cycle, on the cycle's clock
    x_mm: float  # world pose of the rotation centre, from odometry
    y_mm: float
    th_deg: float
    v_mm_s: float  # measured by the robot (SIP)
    w_deg_s: float
    sonar_mm: tuple[float | None, ...]  # latest range per sonar, None before any
    sonar_age_ms: tuple[float | None, ...]  # age of each sonar's latest reading
    mode: Mode
    stop_reason: str | None  # `Stop` as text ("reason: detail") while mode is stop
    cmd_vel_mm_s: int  # what was sent (after safety, envelope and limits)
    cmd_rvel_deg_s: int
    cycle: int = 0  # cycles since the run started
    robot_t_s: float | None = None  # robot time: SIP periods since the run started, lost SIPs too
    switch_reason: str | None = None  # the supervisor's, on a track/avoid switch
    eta_min_mm: float | None = None
    phi_min_deg: float | None = None
    theta_a_deg: float | None = None
    i_min: int | None = None
    nav_vel_mm_s: float | None = None  # what the navigator asked for
    nav_rvel_deg_s: float | None = None
    limiter: str | None = None  # the envelope's verdict: none / slowed / stopped / turn limited
    limiter_reason: str | None = None
    clearance_mm: float | None = None  # the envelope's predicted minimum body clearance
    memory_points: int | None = None  # points in the envelope's sonar memory
    motors_enabled: bool | None = None
    estop: bool | None = None
    stall: bool | None = None
    bumper: str | None = None  # "front" / "rear" / "both" while a bumper is pressed
    battery_v: float | None = None
    state_of_charge_pct: float | None = None  # only robots that report one
    cycle_latency_ms: float | None = None  # SIP arrival to commands written (daemon only)
    overtaken_sips: int | None = None  # SIPs skipped since the last cycle: the daemon was behind
    detour: str | None = None  # the cycle found the robot blocked: the detour taken, or why none

    def as_json(self) -> dict[str, Any]:
        """The message body: every field, in order; non-finite numbers become null."""
        out: dict[str, Any] = {}
        for name in CYCLE_FIELDS:
            value = getattr(self, name)
            if isinstance(value, tuple):
                value = [_finite_or_none(v) for v in value]
            elif isinstance(value, Mode):
                value = value.value
            elif isinstance(value, float):
                value = _finite_or_none(value)
            out[name] = value
        return out

    @classmethod
    def from_json(cls, data: Mapping[str, Any]) -> CycleRecord:
        """A record from a message body (ValueError naming unknown or missing fields)."""
        extra = sorted(set(data) - _FIELD_SET)
        if extra:
            raise ValueError(f"cycle record: unknown fields {extra}")
        missing = sorted(name for name in _REQUIRED if name not in data)
        if missing:
            raise ValueError(f"cycle record: missing fields {missing}")
        values = dict(data)
        try:
            values["mode"] = Mode(values["mode"])
        except ValueError:
            raise ValueError(f"cycle record: mode must be one of {[m.value for m in Mode]}, "
                             f"got {values['mode']!r}") from None
        for name in ("sonar_mm", "sonar_age_ms"):
            seq = values.get(name)
            values[name] = () if seq is None else tuple(
                None if v is None else float(v) for v in (seq if isinstance(seq, list) else [seq]))
        for name in ("x_mm", "y_mm", "th_deg", "v_mm_s", "w_deg_s", "t_s"):
            values[name] = math.nan if values[name] is None else float(values[name])
        return cls(**values)


def _finite_or_none(value: Any) -> Any:
    if isinstance(value, float) and not math.isfinite(value):
        return None
    return value


CYCLE_FIELDS: tuple[str, ...] = tuple(f.name for f in dataclasses.fields(CycleRecord))
_FIELD_SET = frozenset(CYCLE_FIELDS)
_REQUIRED = tuple(f.name for f in dataclasses.fields(CycleRecord)
                  if f.default is dataclasses.MISSING)

_NUM = {"type": "number"}
_NUM_OR_NULL = {"type": ["number", "null"]}
_INT_OR_NULL = {"type": ["integer", "null"]}
_STR_OR_NULL = {"type": ["string", "null"]}
_BOOL_OR_NULL = {"type": ["boolean", "null"]}
_READINGS = {"type": "array", "items": _NUM_OR_NULL}

_PROPERTIES: dict[str, dict[str, Any]] = {
    "t_s": {**_NUM, "description": "seconds since the run's first cycle"},
    "x_mm": _NUM, "y_mm": _NUM, "th_deg": _NUM,
    "v_mm_s": {**_NUM, "description": "measured translational velocity"},
    "w_deg_s": {**_NUM, "description": "measured rotational velocity"},
    "sonar_mm": {**_READINGS, "description": "latest range per sonar, null before any"},
    "sonar_age_ms": {**_READINGS, "description": "age of each sonar's latest reading"},
    "mode": {"type": "string", "enum": [m.value for m in Mode]},
    "stop_reason": _STR_OR_NULL,
    "cmd_vel_mm_s": {"type": "integer"}, "cmd_rvel_deg_s": {"type": "integer"},
    "cycle": {"type": "integer", "description": "cycles since the run started"},
    "robot_t_s": {**_NUM_OR_NULL,
                  "description": "robot time: SIP periods since the run started (lost ones too)"},
    "switch_reason": _STR_OR_NULL,
    "eta_min_mm": _NUM_OR_NULL, "phi_min_deg": _NUM_OR_NULL, "theta_a_deg": _NUM_OR_NULL,
    "i_min": _INT_OR_NULL,
    "nav_vel_mm_s": _NUM_OR_NULL, "nav_rvel_deg_s": _NUM_OR_NULL,
    "limiter": {"type": ["string", "null"],
                "enum": [None, "none", "slowed", "stopped", "turn limited", "backed off"]},
    "limiter_reason": _STR_OR_NULL,
    "clearance_mm": _NUM_OR_NULL, "memory_points": _INT_OR_NULL,
    "motors_enabled": _BOOL_OR_NULL, "estop": _BOOL_OR_NULL, "stall": _BOOL_OR_NULL,
    "bumper": {"type": ["string", "null"], "enum": [None, "front", "rear", "both"]},
    "battery_v": _NUM_OR_NULL, "state_of_charge_pct": _NUM_OR_NULL,
    "cycle_latency_ms": _NUM_OR_NULL,
    "overtaken_sips": {**_INT_OR_NULL,
                       "description": "SIPs a newer one overtook since the last cycle"},
    "detour": {**_STR_OR_NULL,
               "description": "blocked on the path: the detour planned, or why there is none"},
}
assert set(_PROPERTIES) == _FIELD_SET, "every CycleRecord field has a schema entry"

#: JSON Schema of ``/pioneer/cycle`` (registered in every run log).
CYCLE_SCHEMA: dict[str, Any] = {
    "$schema": "https://json-schema.org/draft/2020-12/schema",
    "title": "pioneer.Cycle",
    "description": "One control cycle of pioneer-bridge (one per SIP).",
    "type": "object",
    "additionalProperties": False,
    "required": list(_REQUIRED),
    "properties": {name: _PROPERTIES[name] for name in CYCLE_FIELDS},
}
