"""When the robot is blocked on its path, and a detour should be asked for (pure).

The safety envelope only ever slows or stops a command (and backs a wedged robot off a little):
in front of a passage that is narrower than the body and the margin, or that the sonar memory
closes, the controller drives in, the envelope stops it, backs it off, and it tries again for
good. `BlockedWatch` sees that pattern from the cycle: the closest reference sample has not
advanced by ``progress_points`` for ``after_s`` of robot time, and the envelope stopped or
backed off the robot within the last ``held_within_s`` of it. Then the cycle backs the robot
straight off by ``back_mm`` (at ``back_mm_s``, limited by the envelope like any command, for at
most ``back_max_s``), out of the avoidance's reach of what blocks it, and asks for a detour from
there (`pioneer_bridge.control.detour`); at most ``max_detours`` times per path. A request
that finds no detour counts as one, and the next may come ``after_s`` later.

Why the stop must be recent: a robot that the envelope stopped once on its way into an
avoidance, and that then goes round the obstacle for 12 s without the closest sample moving on,
is not blocked (`tests/bench/test_bench_envelope.py`'s box: with any stop counted, it was sent
500 mm back and round a box it was already passing). A robot at the mouth of a passage it
cannot enter is stopped again every few seconds: driving in, stopped, backed off 100 mm
(`pioneer_bridge.envelope.backoff`), driving in again.

The end-of-run rules (`pioneer_bridge.cycle.ending`) give up after ``no_progress_s`` (40 s):
``after_s`` must be well below that for a detour to be tried at all.
"""

from __future__ import annotations

from dataclasses import dataclass

from pioneer_bridge.envelope import VerdictKind

__all__ = ["BlockedWatch", "DetourRules"]

_HELD_BACK = frozenset((VerdictKind.STOPPED, VerdictKind.BACKED_OFF))


@dataclass(frozen=True, slots=True)
class DetourRules:
    """When a detour is asked for (the daemon's ``[detour]`` table)."""

    enabled: bool = True
    #: robot time (s) without progress along the path ...
    after_s: float = 12.0
    #: ... with the envelope's last stop or back-off at most this long (s) before
    held_within_s: float = 3.0
    #: a detour at most this many times per path
    max_detours: int = 3
    #: progress means the closest sample advanced by this many samples
    progress_points: int = 10
    #: before planning, back straight off this far (mm), so that the robot plans, and starts
    #: its detour, out of the avoidance's reach of what blocks it ...
    back_mm: float = 500.0
    #: ... at this speed (mm/s; the envelope limits it as any command) ...
    back_mm_s: float = 100.0
    #: ... for at most this long (s of robot time): then it plans from where it got to
    back_max_s: float = 10.0

    def __post_init__(self) -> None:
        # key -> (least value, whether it may be equal to it); integers must be integers
        rules = {"after_s": (0.0, False), "held_within_s": (0.0, False), "back_mm": (0.0, True),
                 "back_mm_s": (0.0, False), "back_max_s": (0.0, True), "max_detours": (0, True),
                 "progress_points": (1, True)}
        for name, (least, equal_ok) in rules.items():
            value = getattr(self, name)
            if isinstance(least, int) and (isinstance(value, bool) or not isinstance(value, int)):
                raise ValueError(f"DetourRules.{name}: expected an integer >= {least}, "
                                 f"got {value!r}")
            if not (value > least or (equal_ok and value == least)):
                raise ValueError(f"DetourRules.{name}: must be {'>=' if equal_ok else '>'} "
                                 f"{least:g}, got {value!r}")


class BlockedWatch:
    """Feed every navigated cycle to `step`; it says when to ask for a detour."""

    def __init__(self, rules: DetourRules | None = None) -> None:
        self.rules = rules or DetourRules()
        self.detours = 0
        self.new_path(0.0)

    def new_path(self, t_s: float) -> None:
        """A new reference (a detour, or one given by an operator): progress counts afresh."""
        self._best_i = -1
        self._best_t = t_s
        self._held_t: float | None = None  # the last stop or back-off since the last progress

    def reset(self, t_s: float) -> None:
        """An operator's new path: also the count of detours starts again."""
        self.detours = 0
        self.new_path(t_s)

    def step(self, i_min: int | None, verdict: VerdictKind | None, t_s: float) -> bool:
        """One cycle: the navigator's closest sample, the envelope's verdict on the command
        sent, the robot time. True: blocked, ask for a detour now (the count is taken)."""
        rules = self.rules
        if not rules.enabled or i_min is None:
            return False
        if i_min >= self._best_i + rules.progress_points:
            self._best_i, self._best_t, self._held_t = i_min, t_s, None
            return False
        if verdict in _HELD_BACK:
            self._held_t = t_s
        if (self._held_t is not None and t_s - self._held_t <= rules.held_within_s + 1e-9
                and t_s - self._best_t >= rules.after_s - 1e-9
                and self.detours < rules.max_detours):
            self.detours += 1
            self._best_t, self._held_t = t_s, None  # the next request comes after_s later
            return True
        return False
