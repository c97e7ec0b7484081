"""Properties: from outside the margin, the returned command's sweep (brute force on the
emulator's own drive, tests/envelope/brute.py) stays outside it, or, where the motion in flight
leaves no command that could, does about as well as the best command of a grid; a move sent
instead of a stop that is past saving keeps at least the stop's clearance; the limiter never
raises and only ever scales the command down."""

from __future__ import annotations

import math
import os

import numpy as np
from hypothesis import assume, given, settings
from hypothesis import strategies as st

from pioneer_bridge.envelope import Body, EnvelopeConfig, Pose, VerdictKind, limit_command
from tests.envelope.brute import Scenario, best_clearance, clearance, sweep_clearance

BODY = Body(210.0, 301.0, 425.0)
CFG = EnvelopeConfig()
# The brute force samples every 2 ms and integrates the emulator's drive; the limiter samples
# its own model. Points the limiter only keeps from getting nearer than they are (within the
# sampling slack of the margin) may dip below by a fraction of a millimetre between samples.
TOLERANCE_MM = 1.0
# The suite draws the same examples every run, so that a run cannot fail on a new draw; to hunt
# for counterexamples, set PIONEER_BRIDGE_PROPERTY_EXAMPLES (say 3000): that many random ones.
_SEARCH = int(os.environ.get("PIONEER_BRIDGE_PROPERTY_EXAMPLES", "0"))


def _examples(n: int) -> settings:
    return settings(max_examples=_SEARCH or n, deadline=None, derandomize=not _SEARCH)



@st.composite
def _beside_the_body(draw: st.DrawFn) -> tuple[float, float]:
    """A body-frame point 0-500 mm outside the margin, off one of the four sides."""
    gap = CFG.margin_mm + draw(st.floats(0.0, 500.0))
    along = draw(st.floats(0.0, 1.0))
    x = -BODY.rear_mm + along * (BODY.front_mm + BODY.rear_mm)
    y = (along - 0.5) * BODY.width_mm
    side = draw(st.sampled_from(("front", "rear", "left", "right")))
    if side in ("front", "rear"):
        return (BODY.front_mm + gap if side == "front" else -BODY.rear_mm - gap), y
    return x, (BODY.width_mm / 2.0 + gap) * (1.0 if side == "left" else -1.0)


anywhere = st.tuples(st.floats(-1100.0, 1100.0), st.floats(-1100.0, 1100.0))
body_points = st.lists(st.one_of(_beside_the_body(), anywhere), min_size=1, max_size=6)
# Commands brisk enough to matter near the points; the measured speeds anywhere.
speed = st.one_of(st.floats(-400.0, -150.0), st.floats(150.0, 400.0))
turn = st.one_of(st.floats(-100.0, -30.0), st.floats(30.0, 100.0), st.just(0.0))
any_speed = st.floats(-400.0, 400.0)
any_turn = st.floats(-100.0, 100.0)


def _world(pose: Pose, points: list[tuple[float, float]]) -> np.ndarray:
    c, s = math.cos(pose.th_rad), math.sin(pose.th_rad)
    return np.array([(pose.x_mm + c * x - s * y, pose.y_mm + s * x + c * y) for x, y in points])


def _check(pose: Pose, points: list[tuple[float, float]], v: float, w: float, vm: float,
           wm: float, age: float, latency: float) -> None:
    world = _world(pose, points)
    s = Scenario(x_mm=pose.x_mm, y_mm=pose.y_mm, th_rad=pose.th_rad, v_meas_mm_s=vm,
                 w_meas_deg_s=wm, react_s=age + latency, hold_s=CFG.hold_s,
                 decel_mm_s2=CFG.decel_mm_s2, rot_decel_deg_s2=CFG.rot_decel_deg_s2)
    assume(clearance(s, pose.x_mm, pose.y_mm, pose.th_rad, world) >= CFG.margin_mm)
    verdict = limit_command(v, w, pose=pose, v_meas_mm_s=vm, w_meas_deg_s=wm, points=world,
                            body=BODY, config=CFG, age_s=age, latency_s=latency)
    if verdict.kind is VerdictKind.STOPPED and (vm, wm) != (0.0, 0.0):
        return  # the motion in flight may already be past saving; a stop is all there is
    got = sweep_clearance(s, verdict.v_mm_s, verdict.w_deg_s, world)
    if "the least unsafe" in verdict.reason:
        # Past saving, a move was sent instead of the stop: it must keep at least as much.
        assert (vm, wm) != (0.0, 0.0), verdict
        assert got >= sweep_clearance(s, 0.0, 0.0, world) - TOLERANCE_MM, (verdict, got)
        return
    if got < CFG.margin_mm - TOLERANCE_MM:
        # Allowed only where the motion in flight leaves no command that keeps the margin
        # (moving toward a point just outside it, say): then the command must do about as
        # well as the best of a grid of commands (computed only here: it takes seconds).
        best = best_clearance(s, world)
        assert got >= min(best, CFG.margin_mm) - TOLERANCE_MM, (verdict, got, best)


@_examples(80)
@given(points=body_points, v=speed, w=turn, age=st.floats(0.0, 0.4),
       latency=st.floats(0.0, 0.15), th=st.floats(-math.pi, math.pi))
def test_from_standstill_the_command_never_sweeps_into_the_margin(
        points: list[tuple[float, float]], v: float, w: float, age: float, latency: float,
        th: float) -> None:
    _check(Pose(500.0, -300.0, th), points, v, w, 0.0, 0.0, age, latency)


@_examples(80)
@given(points=body_points, v=speed, w=turn, vm=any_speed, wm=any_turn, age=st.floats(0.0, 0.3),
       latency=st.floats(0.0, 0.1))
def test_while_moving_a_command_other_than_stop_never_sweeps_into_the_margin(
        points: list[tuple[float, float]], v: float, w: float, vm: float, wm: float,
        age: float, latency: float) -> None:
    _check(Pose(0.0, 0.0, 0.3), points, v, w, vm, wm, age, latency)


finite = st.floats(-1e5, 1e5)


@_examples(200)
@given(points=st.lists(st.tuples(finite, finite), max_size=12), v=any_speed, w=any_turn,
       vm=any_speed, wm=any_turn, age=st.floats(0.0, 5.0), latency=st.floats(0.0, 1.0),
       x=finite, y=finite, th=st.floats(-10.0, 10.0))
def test_never_raises_and_only_scales_the_command_down(
        points: list[tuple[float, float]], v: float, w: float, vm: float, wm: float,
        age: float, latency: float, x: float, y: float, th: float) -> None:
    verdict = limit_command(v, w, pose=Pose(x, y, th), v_meas_mm_s=vm, w_meas_deg_s=wm,
                            points=np.array(points).reshape(-1, 2), body=BODY, config=CFG,
                            age_s=age, latency_s=latency)
    assert math.isfinite(verdict.v_mm_s) and math.isfinite(verdict.w_deg_s)
    assert abs(verdict.v_mm_s) <= abs(v) and verdict.v_mm_s * v >= 0.0
    assert abs(verdict.w_deg_s) <= abs(w) and verdict.w_deg_s * w >= 0.0
    assert (verdict.kind is VerdictKind.NONE) == ((verdict.v_mm_s, verdict.w_deg_s) == (v, w))
    assert 0 <= verdict.points <= len(points)
