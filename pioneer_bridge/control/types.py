"""The controller's types at its seams: what a cycle hands the navigator, what comes back, the
modes and the reasons to stop. Everyone else (the control cycle, the benchmark, the log, the
status reply) uses these and never re-parses a string.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from enum import StrEnum

#: The front ring, ARIA order 0..7 (docs/p2os.md §6.2): the sonars a navigator steers by.
FRONT_SONARS = 8


class Mode(StrEnum):
    """What the robot is doing this cycle (the log's ``mode``)."""

    TRACK = "track"  # the trajectory-tracking controller drives
    AVOID = "avoid"  # the avoidance controller drives
    STOP = "stop"  # standing still for a `StopReason`
    DONE = "done"  # the end of the path is reached (latched)
    TELEOP = "teleop"  # driven by an operator's drive requests (`ctl drive`, `teleop`)
    ESCAPE = "escape"  # backing away from a bumper hit (pioneer_bridge.cycle.bumpers)


class StopReason(StrEnum):
    """Why the robot stands still (the log's ``stop_reason``, without its detail)."""

    # the cycle's safety stops, most important first
    LINK_DOWN = "link down"
    SIP_STALE = "no fresh SIP"
    ESTOP = "e-stop pressed"
    MOTORS_OFF = "motors disabled"
    BATTERY = "battery low"
    STALL = "wheel stall"
    BUMPER = "bumper hit"
    BUMPERS_GAVE_UP = "stopped after bumper hits"
    SONAR_STALE = "sonar stale"
    OPERATOR = "operator stop"
    NO_PATH = "no path"
    END_OF_PATH = "end of path"
    # the navigator's
    NO_RULE = "no rule fired"
    END_MISSED = "end of path missed"
    POSE_INVALID = "pose not finite"
    NO_PROGRESS = "no progress"
    OBSTACLE = "obstacle ahead"  # a baseline that stops for obstacles instead of passing them
    TELEOP_IDLE = "no drive request"  # teleop's dead-man
    # the safety envelope's
    ENVELOPE = "envelope"


@dataclass(frozen=True, slots=True)
class Stop:
    """A reason to stand still and what it is about (``detail``, for people)."""

    reason: StopReason
    detail: str | None = None

    def __str__(self) -> str:
        return self.reason.value if self.detail is None else f"{self.reason.value}: {self.detail}"


@dataclass(frozen=True, slots=True)
class NavInput:
    """One cycle's input to a navigator: the world pose (mm, rad), the front ring's latest
    ranges (mm, ARIA order 0..7; None = no reading yet), the measured forward speed (mm/s,
    the SIP's; None = unknown) and which readings the known map explains."""

    x_mm: float
    y_mm: float
    th_rad: float
    sonar_mm: Sequence[float | None] | None = None
    v_mm_s: float | None = None
    #: per front sonar: its latest reading is an echo the known map explains (None: no map)
    sonar_explained: Sequence[bool] | None = None


@dataclass(frozen=True, slots=True)
class NavOutput:
    """One cycle's command from a navigator, and what the cycle log records of its state."""

    v_mm_s: float
    w_deg_s: float
    mode: Mode
    stop: Stop | None = None
    eta_min_mm: float | None = None
    phi_min_deg: float | None = None
    theta_a_deg: float | None = None
    i_min: int | None = None
    switch_reason: str | None = None
    groups_mm: tuple[float, float, float] | None = None  # right, front, left
    switches: int = 0
    global_search: str | None = None  # "start" / "re-search" when the search went global
    to_go_mm: float | None = None  # path left from the closest point to G_N (None: not known)
