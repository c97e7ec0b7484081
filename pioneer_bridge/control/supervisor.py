"""The switch between tracking and avoidance (paper eqs 13-15) with hysteresis, dwell and, for
speed, time to collision.

- Enter avoidance when any sonar group is <= ``enter_mm`` (eq 15, 350 mm), or when the front
  group would be reached within ``ttc_s`` at the measured forward speed v (front / v <= ttc_s,
  i.e. front <= ttc_s v), whichever comes first. A fixed distance is a time only at one speed:
  at 213 mm/s the paper's 350 mm are 1.6 s, at 350 mm/s 1.0 s, less than the robot needs to
  brake to the avoidance creep and turn. Only the front group counts for the time: the side
  groups look at +-50 and +-90 deg, where driving straight on does not close the distance at v.
  ``ttc_s`` = 0 turns this off (the paper's switch). Entering is never delayed: it is the safe
  direction.
- Leave avoidance when every group is > ``leave_mm`` (eq 13 with leave = enter = 350 mm in the
  paper; the default leaves at 450 mm so that one noisy reading near 350 mm does not chatter),
  the front group is also past the time threshold by the same hysteresis band
  (front > ttc_s v + leave_mm - enter_mm), and the robot has been avoiding for at least
  ``min_dwell_cycles`` cycles.
- A passage (``passage_ahead_mm`` > 0): obstacles on both sides, the right and the left group
  each within ``passage_side_mm``, and the sonars that look straight ahead reading farther than
  ``passage_ahead_mm``. The robot tracks through it (leaving avoidance at once if needed;
  the navigator then steers toward the passage's middle, ``passage_centring``): the avoidance
  rules turn away from the nearer side, towards the other one, where a body with 100-150 mm to
  spare on a side gets wedged; the envelope still keeps the body off both. Neither the
  distances nor the time to collision switch to avoidance there.
- Without a measured speed (None) only the distances count.
Every switch carries a reason for the log, and switches are counted.
"""

from __future__ import annotations

from dataclasses import dataclass

from pioneer_bridge.control.config import SupervisorConfig

GROUP_NAMES = ("right", "front", "left")
RIGHT, FRONT, LEFT = 0, 1, 2  # indices of the groups in (right, front, left)


@dataclass(frozen=True, slots=True)
class SupervisorState:
    """The mode after this cycle, the reason if it just switched, and the counters."""

    mode: str  # "track" or "avoid"
    switch_reason: str | None
    switches: int
    cycles_in_mode: int  # cycles run in this mode, this one included
    in_passage: bool = False  # the passage rule held this cycle


class Supervisor:
    """Track/avoid switching; `step` once per cycle with the three group distances (mm) and
    the measured forward speed (mm/s, None if unknown)."""

    def __init__(self, config: SupervisorConfig) -> None:
        self.config = config
        self.mode = "track"
        self.switches = 0
        self.cycles_in_mode = 0

    def ttc_distance_mm(self, v_mm_s: float | None) -> float:
        """The front distance that is ``ttc_s`` away at ``v_mm_s`` (0 when off or standing)."""
        if v_mm_s is None or not v_mm_s > 0.0:
            return 0.0
        return self.config.ttc_s * v_mm_s

    def in_passage(self, groups_mm: tuple[float, float, float], ahead_mm: float | None) -> bool:
        """Obstacles on both sides within ``passage_side_mm`` and nothing straight ahead within
        ``passage_ahead_mm`` (off: ``passage_ahead_mm`` = 0, or the way ahead not known)."""
        cfg = self.config
        return (cfg.passage_ahead_mm > 0.0 and ahead_mm is not None
                and ahead_mm > cfg.passage_ahead_mm
                and groups_mm[RIGHT] <= cfg.passage_side_mm
                and groups_mm[LEFT] <= cfg.passage_side_mm)

    def step(self, groups_mm: tuple[float, float, float],
             v_mm_s: float | None = None, ahead_mm: float | None = None,
             sides_mm: tuple[float, float, float] | None = None) -> SupervisorState:
        """Decide this cycle's mode from (right, front, left) group distances, the measured
        forward speed and the range straight ahead (the sonars nearest the axis). ``sides_mm``:
        the groups of every reading for the passage rule, when ``groups_mm`` leaves some out
        (the known map's, `Navigator`); default ``groups_mm``."""
        cfg = self.config
        reason: str | None = None
        nearest = min(range(3), key=lambda k: groups_mm[k])
        ttc_mm = self.ttc_distance_mm(v_mm_s)
        front = groups_mm[FRONT]
        sides = groups_mm if sides_mm is None else sides_mm
        passage = self.in_passage(sides, ahead_mm)
        if passage:
            if self.mode == "avoid":
                reason = (f"passage: right {sides[RIGHT]:.0f} mm, left "
                          f"{sides[LEFT]:.0f} mm, ahead {ahead_mm:.0f} mm")
                self.mode = "track"
        elif self.mode == "track":
            if groups_mm[nearest] <= cfg.enter_mm:
                reason = (
                    f"{GROUP_NAMES[nearest]} {groups_mm[nearest]:.0f} mm <= {cfg.enter_mm:.0f} mm"
                )
            elif front <= ttc_mm:
                assert v_mm_s is not None
                reason = (f"front {front:.0f} mm: {front / v_mm_s:.2f} s at {v_mm_s:.0f} mm/s "
                          f"<= {cfg.ttc_s:g} s")
            if reason is not None:
                self.mode = "avoid"
        elif (
            groups_mm[nearest] > cfg.leave_mm
            and front > ttc_mm + cfg.leave_mm - cfg.enter_mm
            and self.cycles_in_mode >= cfg.min_dwell_cycles
        ):
            reason = f"all groups > {cfg.leave_mm:.0f} mm after {self.cycles_in_mode} cycles"
            if ttc_mm > cfg.enter_mm:
                reason += f", front > {ttc_mm + cfg.leave_mm - cfg.enter_mm:.0f} mm"
            self.mode = "track"
        if reason is None:
            self.cycles_in_mode += 1
        else:
            self.switches += 1
            self.cycles_in_mode = 1  # this cycle already runs in the new mode
        return SupervisorState(self.mode, reason, self.switches, self.cycles_in_mode, passage)
