"""When the cycle calls the robot blocked on its path, and what it does then."""

from __future__ import annotations

import numpy as np
import pytest

from pioneer_bridge.config import Limits, Safety, StartPose
from pioneer_bridge.control.trajectory import Trajectory, line_trajectory
from pioneer_bridge.control.types import Mode, NavInput, NavOutput, StopReason
from pioneer_bridge.cycle.blocked import BlockedWatch, DetourRules
from pioneer_bridge.cycle.loop import ControlLoop, WorldPose
from pioneer_bridge.envelope import Envelope, VerdictKind
from protocol import Sip, SonarReading, robot_params

STOPPED, NONE = VerdictKind.STOPPED, VerdictKind.NONE


def _run(watch: BlockedWatch, steps: list[tuple[int, VerdictKind | None]], dt: float = 0.1,
         t0: float = 0.0) -> list[float]:
    """Feed (i_min, verdict) cycles every ``dt``; the times the watch said "blocked"."""
    return [round(t0 + k * dt, 6) for k, (i, kind) in enumerate(steps)
            if watch.step(i, kind, t0 + k * dt)]


def test_no_progress_while_held_back_for_after_s_is_blocked() -> None:
    watch = BlockedWatch(DetourRules(after_s=5.0))
    fired = _run(watch, [(100, STOPPED)] * 80)
    assert fired == [5.0]                      # then the next request waits after_s again
    assert watch.detours == 1


def test_progress_or_no_intervention_is_not_blocked() -> None:
    moving = BlockedWatch(DetourRules(after_s=5.0))
    # Stopped every other cycle but advancing a sample per cycle: 10 samples a second.
    assert _run(moving, [(100 + k, STOPPED if k % 2 else NONE) for k in range(200)]) == []
    waiting = BlockedWatch(DetourRules(after_s=5.0))
    # Standing for 20 s with the envelope never stopping it (the controller's own choice).
    assert _run(waiting, [(100, NONE)] * 200) == []


def test_only_a_recent_stop_makes_a_robot_blocked() -> None:
    # Stopped once on the way into an avoidance, then going round the obstacle for 20 s
    # without the closest sample moving on: not blocked.
    passing = BlockedWatch(DetourRules(after_s=5.0, held_within_s=3.0))
    assert _run(passing, [(100, STOPPED)] * 5 + [(100, NONE)] * 195) == []
    # At the mouth of a passage: stopped again every 2.5 s (in, stopped, backed off, in again).
    mouth = BlockedWatch(DetourRules(after_s=5.0, held_within_s=3.0))
    assert _run(mouth, [(100, STOPPED if k % 25 == 0 else NONE) for k in range(80)]) == [5.0]
    # Stopped every 4 s (at 0, 4, 8 s): at 5 s the last stop is 1 s old, so it is blocked then,
    # and again 5 s later (the stop at 8 s is 2 s old).
    slower = BlockedWatch(DetourRules(after_s=5.0, held_within_s=3.0))
    steps = [(100, STOPPED if k % 40 == 0 else NONE) for k in range(120)]
    assert _run(slower, steps) == [5.0, 10.0]
    # Only stops at most 0.5 s old count: not at 5 s, but at the stop at 8 s.
    assert _run(BlockedWatch(DetourRules(after_s=5.0, held_within_s=0.5)), steps) == [8.0]


def test_requests_are_spaced_and_counted_up_to_max_detours() -> None:
    watch = BlockedWatch(DetourRules(after_s=5.0, max_detours=2))
    assert _run(watch, [(100, STOPPED)] * 300) == [5.0, 10.0]
    watch.reset(30.0)                          # an operator's new path: a fresh count
    assert _run(watch, [(7, STOPPED)] * 60, t0=30.0) == [35.0]


def test_off_gives_no_request() -> None:
    watch = BlockedWatch(DetourRules(enabled=False, after_s=1.0))
    assert _run(watch, [(100, STOPPED)] * 100) == []


@pytest.mark.parametrize("bad", [{"after_s": 0.0}, {"held_within_s": 0.0}, {"max_detours": -1},
                                 {"progress_points": 0}, {"back_mm": -1.0}])
def test_bad_rules_name_their_field(bad: dict[str, float]) -> None:
    with pytest.raises(ValueError, match=f"DetourRules.{next(iter(bad))}"):
        DetourRules(**bad)  # type: ignore[arg-type]


# -- the cycle ---------------------------------------------------------------------------------

P2DE = robot_params("p2de")
MOTORS_ON = 0x0001


class Standing:
    """A navigator that drives ahead and never gets on: its closest sample stays at 5."""

    def __init__(self, name: str) -> None:
        self.name = name

    def step(self, nav_input: NavInput) -> NavOutput:
        return NavOutput(v_mm_s=200.0, w_deg_s=0.0, mode=Mode.TRACK, i_min=5)


class Replanner:
    """Records its calls; hands back a navigator on a fixed detour, or a reason."""

    def __init__(self, result: str | None = None) -> None:
        self.calls: list[tuple[Trajectory, tuple[float, float], int, int]] = []
        self.result = result
        self.detour = line_trajectory((0.0, 0.0), (0.0, 2000.0), 20.0)

    def __call__(self, reference: Trajectory, pose: WorldPose, i_min: int,
                 points: np.ndarray, keep_mm: float) -> object:
        assert keep_mm == Envelope(P2DE).config.margin_mm  # the envelope's margin is passed on
        self.calls.append((reference, (pose.x_mm, pose.y_mm), i_min, points.shape[0]))
        if self.result is not None:
            return self.result

        class Found:
            trajectory = self.detour

            def describe(self) -> str:
                return "a test detour"

        return Standing("detour"), Found()


def _blocked_loop(replanner: Replanner) -> ControlLoop:
    """A loop whose envelope stops every forward command: each SIP has sonar 3 (10° left)
    reading an obstacle 150 mm ahead of the front ring."""
    reference = line_trajectory((0.0, 0.0), (3000.0, 0.0), 20.0)
    return ControlLoop(P2DE, start=StartPose(), limits=Limits(), safety_cfg=Safety(
        sonar_max_age_s=100.0), navigator=Standing("first"), trajectory_len=reference.n + 1,
        envelope=Envelope(P2DE), reference=reference,
        replanner=replanner,  # type: ignore[arg-type]
        detour_rules=DetourRules(after_s=2.0, back_mm=0.0))


BLOCKED_SIP = Sip(flags=MOTORS_ON,
                  sonar=(SonarReading(3, round(150.0 / P2DE.range_conv_mm)),))


def _cycles(loop: ControlLoop, n: int) -> list[str]:
    """Run ``n`` cycles of the blocked robot; the detour texts they gave."""
    texts = []
    for k in range(n):
        out = loop.on_sip(BLOCKED_SIP, 0.1 * k)
        if out.detour is not None:
            texts.append(out.detour.text)
    return texts


def test_a_blocked_cycle_backs_off_then_follows_the_detour_it_was_given() -> None:
    replanner = Replanner()
    loop = _blocked_loop(replanner)
    texts = _cycles(loop, 60)
    assert texts[0].startswith("blocked on the path: backing off")
    assert texts[1] == "blocked on the path: a test detour"
    reference, _, i_min, points = replanner.calls[0]
    assert reference.n == 150 and i_min == 5      # the reference in use, from its sample 5
    assert points > 0                             # the memory's points, to plan around
    assert getattr(loop.navigator, "name", None) == "detour"
    assert loop.reference is replanner.detour and loop.trajectory_len == replanner.detour.n + 1
    # Blocked on the detour too (this navigator never gets on): the next request, after_s
    # later, is off the detour, the reference now in use.
    assert len(replanner.calls) == 2 and replanner.calls[1][0] is replanner.detour


def test_no_detour_is_logged_and_the_robot_keeps_its_path() -> None:
    loop = _blocked_loop(Replanner("no path: boxed in"))
    texts = _cycles(loop, 40)
    assert "blocked on the path, no detour: no path: boxed in" in texts
    assert getattr(loop.navigator, "name", None) == "first"


def test_an_operator_stop_is_not_blocked() -> None:
    replanner = Replanner()
    loop = _blocked_loop(replanner)
    loop.operator_stop = True
    for k in range(60):
        out = loop.on_sip(BLOCKED_SIP, 0.1 * k)
        assert out.stop is not None and out.stop.reason is StopReason.OPERATOR
        assert out.detour is None
    assert replanner.calls == []



def test_backing_off_goes_straight_back_until_back_max_s_then_plans() -> None:
    replanner = Replanner()
    loop = _blocked_loop(replanner)
    loop.blocked = BlockedWatch(DetourRules(after_s=2.0, back_mm=300.0, back_max_s=1.0))
    events: list[tuple[int, str]] = []
    sent: list[tuple[Mode, int, int]] = []
    for k in range(45):
        out = loop.on_sip(BLOCKED_SIP, 0.1 * k)
        sent.append((out.mode, out.cmd_vel_mm_s, out.cmd_rvel_deg_s))
        if out.detour is not None:
            events.append((k, out.detour.text))
    (k_back, back), (k_plan, plan) = events[:2]
    assert back.startswith("blocked on the path: backing off up to 300 mm")
    assert plan == "blocked on the path: a test detour"
    # In between: straight back at back_mm_s (nothing behind the robot in its memory); these
    # SIPs never move, so it plans after back_max_s of robot time instead of 300 mm.
    assert set(sent[k_back + 1:k_plan + 1]) == {(Mode.ESCAPE, -100, 0)}
    assert k_plan - k_back == pytest.approx(10, abs=1)
