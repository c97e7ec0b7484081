"""The switch between tracking and avoidance (paper eqs 13-15) with hysteresis and dwell.

- Enter avoidance when any sonar group is <= ``enter_mm`` (eq 15, 350 mm). Entering is never
  delayed: it is the safe direction.
- Leave avoidance when every group is > ``leave_mm`` (eq 13 with leave = enter = 350 mm in the
  paper; the default leaves at 450 mm so that one noisy reading near 350 mm does not chatter)
  and the robot has been avoiding for at least ``min_dwell_cycles`` cycles.
Every switch carries a reason for the log, and switches are counted.
"""

from __future__ import annotations

from dataclasses import dataclass

from pioneer_bridge.control.config import SupervisorConfig

GROUP_NAMES = ("right", "front", "left")


@dataclass(frozen=True, slots=True)
class SupervisorState:
    """The mode after this cycle, the reason if it just switched, and the counters."""

    mode: str  # "track" or "avoid"
    switch_reason: str | None
    switches: int
    cycles_in_mode: int  # cycles run in this mode, this one included


class Supervisor:
    """Track/avoid switching; `step` once per cycle with the three group distances (mm)."""

    def __init__(self, config: SupervisorConfig) -> None:
        self.config = config
        self.mode = "track"
        self.switches = 0
        self.cycles_in_mode = 0

    def step(self, groups_mm: tuple[float, float, float]) -> SupervisorState:
        """Decide this cycle's mode from (right, front, left) group distances."""
        cfg = self.config
        reason: str | None = None
        nearest = min(range(3), key=lambda k: groups_mm[k])
        if self.mode == "track":
            if groups_mm[nearest] <= cfg.enter_mm:
                reason = (
                    f"{GROUP_NAMES[nearest]} {groups_mm[nearest]:.0f} mm <= {cfg.enter_mm:.0f} mm"
                )
                self.mode = "avoid"
        elif groups_mm[nearest] > cfg.leave_mm and self.cycles_in_mode >= cfg.min_dwell_cycles:
            reason = f"all groups > {cfg.leave_mm:.0f} mm after {self.cycles_in_mode} cycles"
            self.mode = "track"
        if reason is None:
            self.cycles_in_mode += 1
        else:
            self.switches += 1
            self.cycles_in_mode = 1  # this cycle already runs in the new mode
        return SupervisorState(self.mode, reason, self.switches, self.cycles_in_mode)
