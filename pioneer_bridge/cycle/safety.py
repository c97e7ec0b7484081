"""Safety stops: the pure decision of whether the robot must stand still this cycle, and why.

Evaluated once per cycle on fresh data (and by the reader's timer when SIPs stop coming), so a stop
clears only when the data that caused it is fresh again ("resume only on fresh data"). The order
of the checks is the order of the reasons' importance: the first that applies is reported.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

from pioneer_bridge.config import Safety
from pioneer_bridge.control.types import Stop, StopReason


@dataclass(frozen=True, slots=True)
class SafetyInput:
    """What the safety check looks at, all times in seconds on one monotonic clock."""

    now_s: float
    link_up: bool
    last_sip_s: float | None
    estop: bool = False
    stall_left: bool = False
    stall_right: bool = False
    #: age of the latest reading of each front sonar; None = no reading since the link came up
    sonar_age_s: Sequence[float | None] = ()
    #: when the link came up (a missing reading counts as old as the session)
    session_start_s: float = 0.0
    operator_stop: bool = False
    path_done: bool = False
    has_path: bool = True
    #: the SIP's motors flag (None: not known)
    motors_enabled: bool | None = True
    #: why the motors are off, for people (what to do about it)
    motors_detail: str | None = None
    #: the battery stop, latched by the cycle (the voltage it saw and the shutdown voltage)
    battery_detail: str | None = None
    #: robot seconds per host second (`pioneer_bridge.cycle.clock.RobotClock.rate`), taken as at
    #: least 1: the last SIP's age and the sonars' ages count in robot time, the time the robot
    #: drives and its sonars fire on, so that an emulator at ``--speed K`` is held to the same
    #: rules as the robot (on a robot the rate is 1, and a low estimate never delays a stop)
    time_rate: float = 1.0

    def robot_s(self, host_s: float) -> float:
        """A host-clock duration in robot time (`time_rate`, at least 1)."""
        return host_s * max(1.0, self.time_rate)


def check(inp: SafetyInput, cfg: Safety) -> Stop | None:
    """The first reason to stop that applies, or None (the robot may move)."""
    if not inp.link_up:
        return Stop(StopReason.LINK_DOWN)
    age = None if inp.last_sip_s is None else inp.robot_s(inp.now_s - inp.last_sip_s)
    if age is None or age > cfg.sip_stale_s:
        detail = "no SIP yet" if age is None else f"last SIP {age * 1000:.0f} ms ago"
        return Stop(StopReason.SIP_STALE, detail)
    if inp.estop:
        return Stop(StopReason.ESTOP)
    if inp.battery_detail is not None:
        return Stop(StopReason.BATTERY, inp.battery_detail)
    if inp.motors_enabled is False:
        return Stop(StopReason.MOTORS_OFF, inp.motors_detail)
    if cfg.stop_on_stall and (inp.stall_left or inp.stall_right):
        side = "both" if inp.stall_left and inp.stall_right else (
            "left" if inp.stall_left else "right")
        return Stop(StopReason.STALL, f"{side} wheel")
    stale = stale_sonars(inp, cfg.sonar_max_age_s)
    if stale:
        return Stop(StopReason.SONAR_STALE, "sonar " + ",".join(map(str, stale)) +
                    f" older than {cfg.sonar_max_age_s * 1000:.0f} ms")
    if inp.operator_stop:
        return Stop(StopReason.OPERATOR)
    if not inp.has_path:
        return Stop(StopReason.NO_PATH)
    if inp.path_done:
        return Stop(StopReason.END_OF_PATH)
    return None


def stale_sonars(inp: SafetyInput, max_age_s: float) -> list[int]:
    """Indices of sonars whose latest reading is older than ``max_age_s`` of robot time (host
    ages times ``time_rate``, at least 1).

    A sonar with no reading yet is as old as the session, so the robot may start moving before
    the whole ring has fired once, but not drive for long on a ring that never reports.
    """
    session_age_s = inp.now_s - inp.session_start_s
    return [index for index, age in enumerate(inp.sonar_age_s)
            if inp.robot_s(session_age_s if age is None else age) > max_age_s]
