"""What the daemon does with each control cycle once its commands are out: one listener a job.

The session runs the cycle (`pioneer_bridge.cycle.loop`) and writes the commands; the daemon then
hands the cycle's output and record to each listener in turn (python-can's ``Listener`` shape):

- `ModeReporter`: a message when the mode, the stop reason or the motors' state changes;
- `SystemdReporter`: READY=1 after the first cycle, WATCHDOG=1 only from completed cycles,
  STATUS= every few seconds;
- `ProgressReporter`: a status snapshot to a callback (the demo's progress line);
- `UntilDone`: the end-of-run rules of `pioneer_bridge.cycle.ending`, in robot time.

The run log's writer (`pioneer_bridge.logs.writer.RunLog`) is a listener of the same shape,
wrapped by the daemon so that a failing disk stops logging, never the robot.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any, Protocol

import structlog

from pioneer_bridge.control.types import Mode
from pioneer_bridge.cycle.ending import EndingRules, RunEnd, RunEnding
from pioneer_bridge.cycle.loop import CycleOutput
from pioneer_bridge.logs.record import CycleRecord
from pioneer_bridge.status import Status

log = structlog.get_logger("pioneer_bridge")

SD_STATUS_EVERY_S = 5.0  # STATUS= line for `systemctl status`


class CycleListener(Protocol):
    """Called after every cycle, in order, once its commands are written."""

    def on_cycle(self, out: CycleOutput, record: CycleRecord, log_time_ns: int,
                 now_s: float) -> None: ...


class ModeReporter:
    """Tell the operator when the robot changes what it does (not every cycle)."""

    def __init__(self) -> None:
        self._last: tuple[Mode, str | None] | None = None
        self.motors_enabled: bool | None = None

    def on_cycle(self, out: CycleOutput, record: CycleRecord, log_time_ns: int,
                 now_s: float) -> None:
        key = (out.mode, record.stop_reason)
        if key != self._last:
            self._last = key
            if out.mode is Mode.STOP:
                log.warning("stop", reason=record.stop_reason)
            else:
                log.info("mode", mode=out.mode.value, reason=record.switch_reason)
        motors = record.motors_enabled
        if motors is not None and motors != self.motors_enabled:
            self.motors_enabled = motors
            log.info("motors", enabled=motors)


class BatteryReporter:
    """A warning once the battery is at the robot's low-battery voltage (again only after it
    has recovered by ``rearm_v``); the stop at the shutdown voltage is the cycle's own."""

    def __init__(self, low_v: Callable[[], float | None], warn: Callable[[str], None],
                 rearm_v: float = 0.5) -> None:
        self.low_v = low_v
        self.warn = warn
        self.rearm_v = rearm_v
        self.warned = False

    def on_cycle(self, out: CycleOutput, record: CycleRecord, log_time_ns: int,
                 now_s: float) -> None:
        low, volts = self.low_v(), record.battery_v
        if low is None or volts is None or volts <= 0.0:
            return
        if not self.warned and volts <= low:
            self.warned = True
            self.warn(f"battery low: {volts:.1f} V at or below {low:.1f} V; charge it soon")
        elif self.warned and volts > low + self.rearm_v:
            self.warned = False


class SystemdReporter:
    """systemd's notifications, driven by completed cycles only (never a separate timer)."""

    def __init__(self, notifier: Any, watchdog_every_s: float | None,
                 snapshot: Callable[[], Status], ready_text: Callable[[], str]) -> None:
        self.notifier = notifier
        self.watchdog_every_s = watchdog_every_s
        self.snapshot = snapshot
        self.ready_text = ready_text
        self.ready_sent = False
        self._last_watchdog_s = -math.inf
        self._last_status_s = -math.inf

    def on_cycle(self, out: CycleOutput, record: CycleRecord, log_time_ns: int,
                 now_s: float) -> None:
        if not self.ready_sent:
            self.ready_sent = True
            self.notifier.ready(self.ready_text())
        if self.watchdog_every_s is not None and \
                now_s - self._last_watchdog_s >= self.watchdog_every_s:
            self._last_watchdog_s = now_s
            self.notifier.watchdog()
        if now_s - self._last_status_s >= SD_STATUS_EVERY_S:
            self._last_status_s = now_s
            self.notifier.status(self.snapshot().one_line())


class ProgressReporter:
    """A status snapshot to ``sink`` every ``every_s`` seconds."""

    def __init__(self, sink: Callable[[Status], None], snapshot: Callable[[], Status],
                 every_s: float) -> None:
        self.sink = sink
        self.snapshot = snapshot
        self.every_s = every_s
        self._last_s = -math.inf

    def on_cycle(self, out: CycleOutput, record: CycleRecord, log_time_ns: int,
                 now_s: float) -> None:
        if now_s - self._last_s >= self.every_s:
            self._last_s = now_s
            self.sink(self.snapshot())


class UntilDone:
    """End a scripted run by the shared end-of-run rules; ``on_end`` gets the `RunEnd` once."""

    def __init__(self, on_end: Callable[[RunEnd], None], rules: EndingRules | None = None) -> None:
        self.ending = RunEnding(rules)
        self.on_end = on_end
        self._reported = False

    def new_path(self, robot_t_s: float) -> None:
        """A new path: its progress is counted from now."""
        self.ending = RunEnding(self.ending.rules)
        self.ending.reset_progress(robot_t_s)
        self._reported = False

    def on_cycle(self, out: CycleOutput, record: CycleRecord, log_time_ns: int,
                 now_s: float) -> None:
        end = self.ending.update(out, out.robot_t_s, record.w_deg_s)
        if end is None and out.detour is not None and out.detour.trajectory is not None:
            # A detour: a new reference from the next cycle on (this cycle's is the old one).
            self.ending.reset_progress(out.robot_t_s)
        if end is not None and not self._reported:
            self._reported = True
            self.on_end(end)
