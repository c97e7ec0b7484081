"""The limiter on plain-number situations, each checked against the brute-force sweep of the
emulator's own drive (tests/envelope/brute.py)."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

from pioneer_bridge.envelope import (
    Body,
    EnvelopeConfig,
    Pose,
    SonarMemory,
    Verdict,
    VerdictKind,
    limit_command,
)
from protocol import robot_params
from sim.kinematics import Drive, MotionLimits, integrate_pose
from tests.envelope.brute import Scenario, clearance, sweep_clearance

P2DE = robot_params("p2de")
BODY = Body.from_params(P2DE)
CFG = EnvelopeConfig()
MARGIN = CFG.margin_mm
HERE = Pose(0.0, 0.0, 0.0)


def _limit(v: float, w: float, points: list[tuple[float, float]], *, vm: float = 0.0,
           wm: float = 0.0, age: float = 0.05, latency: float = 0.03,
           pose: Pose = HERE, config: EnvelopeConfig = CFG,
           memory: SonarMemory | None = None) -> Verdict:
    return limit_command(v, w, pose=pose, v_meas_mm_s=vm, w_meas_deg_s=wm,
                         points=np.array(points, dtype=float).reshape(-1, 2), body=BODY,
                         config=config, age_s=age, latency_s=latency,
                         latest=() if memory is None else memory.latest)


def _scenario(vm: float = 0.0, wm: float = 0.0, react: float = 0.08,
              pose: Pose = HERE) -> Scenario:
    return Scenario(x_mm=pose.x_mm, y_mm=pose.y_mm, th_rad=pose.th_rad, v_meas_mm_s=vm,
                    w_meas_deg_s=wm, react_s=react, hold_s=CFG.hold_s,
                    decel_mm_s2=CFG.decel_mm_s2, rot_decel_deg_s2=CFG.rot_decel_deg_s2)


# Ahead and to the right: what the front ring sees and the avoidance turns away from.
AHEAD_RIGHT = [(450.0, -250.0), (450.0, -300.0), (500.0, -250.0)]
# Beside the right rear corner (301 mm behind the wheels), 117.5 mm off the right side: only
# memory knows it, a P2-DE has no sonar there.
BEHIND_RIGHT = (-250.0, -330.0)


def test_the_rear_corner_does_not_swing_into_a_remembered_point() -> None:
    points = [*AHEAD_RIGHT, BEHIND_RIGHT]
    s = _scenario()
    assert sweep_clearance(s, 0.0, 40.0, points) < MARGIN      # the full turn would swing in
    verdict = _limit(0.0, 40.0, points)
    assert verdict.kind is VerdictKind.TURN_LIMITED
    assert verdict.v_mm_s == 0.0 and 0.0 <= verdict.w_deg_s < 40.0
    assert sweep_clearance(s, verdict.v_mm_s, verdict.w_deg_s, points) >= MARGIN - 1.0
    assert "(-250, -330)" in verdict.reason
    # Without the remembered point the same turn is free, and turning right is free anyway.
    assert _limit(0.0, 40.0, AHEAD_RIGHT).kind is VerdictKind.NONE
    assert _limit(0.0, -40.0, points).kind is VerdictKind.NONE


WALL_AHEAD = [(600.0, y) for y in np.arange(-400.0, 401.0, 50.0)]


def test_a_straight_approach_is_slowed_to_stop_before_the_margin() -> None:
    s = _scenario(vm=200.0)
    assert sweep_clearance(s, 400.0, 0.0, WALL_AHEAD) < MARGIN
    verdict = _limit(400.0, 0.0, WALL_AHEAD, vm=200.0)
    assert verdict.kind is VerdictKind.SLOWED
    assert 0.0 < verdict.v_mm_s < 400.0 and verdict.w_deg_s == 0.0
    assert sweep_clearance(s, verdict.v_mm_s, 0.0, WALL_AHEAD) >= MARGIN - 1.0
    assert verdict.points == len(WALL_AHEAD)
    assert MARGIN <= verdict.clearance_mm < math.inf


def test_closed_loop_the_robot_stops_at_the_margin_of_a_wall() -> None:
    """Each 100 ms: limit 400 mm/s toward the wall, drive the emulator's drive (accelerating
    and braking at 300 mm/s²) for the cycle; the body never gets within the margin, and it
    ends up standing close to it rather than short of it."""
    limits = MotionLimits(2000.0, 500.0, 300.0, 300.0, 100.0, 100.0, 2000.0, 500.0)
    drive = Drive(limits, 0.0056)
    drive.enable(True)
    x, y, th = -500.0, 0.0, 0.0
    pts = np.array(WALL_AHEAD)
    s = _scenario()
    nearest = math.inf
    for _ in range(80):
        verdict = _limit(400.0, 0.0, WALL_AHEAD, vm=drive.v_mm_s, wm=drive.w_deg_s, age=0.0,
                         latency=0.0, pose=Pose(x, y, th))
        drive.set_vel(verdict.v_mm_s)
        drive.set_rvel(verdict.w_deg_s)
        for _ in range(50):
            v, w = drive.advance(0.002, math.degrees(th))
            x, y, th = integrate_pose(x, y, th, v, math.radians(w), 0.002)
            nearest = min(nearest, clearance(s, x, y, th, pts))
    assert nearest >= MARGIN - 1.0
    assert drive.v_mm_s == 0.0
    assert clearance(s, x, y, th, pts) < 2.0 * MARGIN


def test_backing_away_from_a_point_inside_the_margin_is_allowed() -> None:
    too_close = [(260.0, 0.0)]                    # 50 mm ahead of the front face
    assert _limit(-150.0, 0.0, too_close).kind is VerdictKind.NONE
    forward = _limit(150.0, 0.0, too_close)
    assert forward.kind is VerdictKind.STOPPED
    assert "already 50 mm" in forward.reason


def test_turning_away_from_a_point_inside_the_margin_is_allowed() -> None:
    beside = [(150.0, -260.0)]                    # 47.5 mm off the right side, near the front
    assert _limit(0.0, 30.0, beside).kind is VerdictKind.NONE
    toward = _limit(0.0, -30.0, beside)
    assert toward.kind is VerdictKind.STOPPED


def test_a_turn_is_preferred_to_a_stop() -> None:
    ahead_left = [(280.0, 150.0)]                 # 70 mm ahead of the face, left of centre
    verdict = _limit(200.0, 30.0, ahead_left)
    assert verdict.kind is VerdictKind.SLOWED
    assert verdict.w_deg_s == 30.0 and 0.0 <= verdict.v_mm_s < 200.0
    s = _scenario()
    assert sweep_clearance(s, verdict.v_mm_s, verdict.w_deg_s, ahead_left) >= 70.0 - 1.0


def test_a_robot_already_driving_into_the_margin_is_stopped_and_told_so() -> None:
    verdict = _limit(400.0, 0.0, [(700.0, 0.0)], vm=400.0, age=0.3)
    assert verdict.kind is VerdictKind.STOPPED and verdict.clearance_mm < MARGIN
    assert "in flight" in verdict.reason


def _free_ahead_memory(at_x_mm: float) -> SonarMemory:
    """A memory whose forward sonars (2-5) last saw nothing (5000 mm) from x = at_x_mm."""
    memory = SonarMemory(P2DE.sonar_poses, CFG)
    memory.observe([(i, 5000.0) for i in (2, 3, 4, 5)], Pose(at_x_mm, 0.0, 0.0), 0.0)
    return memory


def _stopping_distance(vm: float, react: float, v: float) -> float:
    """How far the emulator's drive goes: vm for react, v for hold_s, then stop."""
    limits = MotionLimits(2000.0, 500.0, 1e9, CFG.decel_mm_s2, 1e9, 100.0, 2000.0, 500.0)
    drive = Drive(limits, 0.0056)
    drive.enable(True)
    drive.v_mm_s = vm
    travelled = 0.0
    for target, duration in ((vm, react), (v, CFG.hold_s), (0.0, 10.0)):
        drive.set_vel(target)
        for _ in range(round(duration / 0.0005)):
            travelled += drive.advance(0.0005, 0.0)[0] * 0.0005
    return travelled


def test_old_data_slows_the_robot_to_what_it_can_stop_in() -> None:
    memory = _free_ahead_memory(-3800.0)  # seen free 5000 mm ahead, 3800 mm of driving ago
    fresh = _limit(800.0, 0.0, [], vm=300.0, age=0.05, memory=memory)
    stale = _limit(800.0, 0.0, [], vm=300.0, age=0.6, memory=memory)
    assert fresh.kind is VerdictKind.SLOWED and "sonar" in fresh.reason
    assert 0.0 < stale.v_mm_s < fresh.v_mm_s < 800.0
    # At the limit the emulator's drive stops just inside the free space, less the margin.
    # The forward sonars sit at x = 148 and 166 looking ±30° and ±10°: the nearest end of
    # the free space ahead is sonar 2's or 5's.
    free = 148.0 + 5000.0 * math.cos(math.radians(30.0)) - 3800.0 - BODY.front_mm
    for verdict, react in ((fresh, 0.08), (stale, 0.63)):
        assert _stopping_distance(300.0, react, verdict.v_mm_s) <= free - MARGIN + 0.5
        assert _stopping_distance(300.0, react, verdict.v_mm_s + 5.0) > free - MARGIN


def test_a_lossy_link_slows_the_robot_rather_than_blinding_it() -> None:
    memory = _free_ahead_memory(0.0)
    speeds = [_limit(400.0, 0.0, [], vm=0.0, pose=Pose(x, 0.0, 0.0), memory=memory).v_mm_s
              for x in (0.0, 3900.0, 4100.0, 4300.0)]
    assert speeds[0] == 400.0
    assert all(a > b for a, b in zip(speeds[1:], speeds[2:], strict=False))
    assert speeds[-1] == 0.0   # the front face is past the free space sonar 2 saw
    memory.observe([(i, 5000.0) for i in (2, 3, 4, 5)], Pose(4300.0, 0.0, 0.0), 1.0)
    assert _limit(400.0, 0.0, [], pose=Pose(4300.0, 0.0, 0.0), memory=memory).v_mm_s == 400.0


def test_reversing_looks_at_the_rear_ring_and_nothing_else() -> None:
    memory = _free_ahead_memory(-4800.0)   # the front is nearly out of free space
    assert _limit(300.0, 0.0, [], memory=memory).v_mm_s < 300.0
    assert _limit(-300.0, 0.0, [], memory=memory).kind is VerdictKind.NONE  # no rear sonar


def test_off_zero_and_bad_input() -> None:
    off = EnvelopeConfig(enabled=False)
    passed = _limit(400.0, 0.0, WALL_AHEAD, vm=400.0, config=off)
    assert (passed.v_mm_s, passed.kind, passed.reason) == (400.0, VerdictKind.NONE, "envelope off")
    still = _limit(0.0, 0.0, WALL_AHEAD)
    assert (still.v_mm_s, still.w_deg_s, still.kind) == (0.0, 0.0, VerdictKind.NONE)
    bad = _limit(math.nan, 0.0, WALL_AHEAD)
    assert (bad.v_mm_s, bad.w_deg_s, bad.kind) == (0.0, 0.0, VerdictKind.STOPPED)
    assert bad.reason == "bad input: v_mm_s = nan"
    assert _limit(100.0, 0.0, [], age=-1.0).reason == "bad input: age_s = -1.0 < 0"


def test_a_point_out_of_reach_is_not_considered() -> None:
    verdict = _limit(200.0, 10.0, [(5000.0, 5000.0), (-3000.0, 0.0)])
    assert (verdict.kind, verdict.points, verdict.clearance_mm) == (VerdictKind.NONE, 0,
                                                                    math.inf)


@pytest.mark.parametrize("heading_deg", [0.0, 90.0, -135.0])
def test_the_world_frame_does_not_matter(heading_deg: float) -> None:
    th = math.radians(heading_deg)
    pose = Pose(1234.0, -567.0, th)
    c, s = math.cos(th), math.sin(th)
    world = [(pose.x_mm + c * x - s * y, pose.y_mm + s * x + c * y)
             for x, y in [*AHEAD_RIGHT, BEHIND_RIGHT]]
    here = _limit(0.0, 40.0, [*AHEAD_RIGHT, BEHIND_RIGHT])
    there = _limit(0.0, 40.0, world, pose=pose)
    assert (there.kind, there.w_deg_s) == (here.kind, here.w_deg_s)
    assert there.clearance_mm == pytest.approx(here.clearance_mm, abs=1e-6)



def test_the_sweep_starts_at_the_speed_the_robot_is_turning_up_to() -> None:
    # Standing, told to turn left at 10 deg/s: the rear right corner (301 mm behind the wheels,
    # 212.5 mm to the right) swings towards a point behind it, but stays over 100 mm away. If
    # the robot is still speeding up to an earlier 100 deg/s turn (the in-flight speed the
    # cycle passes as the measured one), it swings far enough in the 0.15 s before this
    # command acts to come within the margin: stopped.
    point = [(-335.0, -320.0)]
    standing = _limit(0.0, 10.0, point, wm=0.0, latency=0.1)
    assert standing.kind is VerdictKind.NONE and standing.clearance_mm > MARGIN
    turning = _limit(0.0, 10.0, point, wm=100.0, latency=0.1)
    assert turning.kind is VerdictKind.STOPPED and turning.clearance_mm < MARGIN


def test_a_command_that_stays_in_force_longer_is_checked_for_as_long() -> None:
    # Four SIPs lost in a row: the command holds 0.4 s, not one period, before the next one.
    one_period = _limit(400.0, 0.0, WALL_AHEAD, vm=200.0)
    held = limit_command(400.0, 0.0, pose=HERE, v_meas_mm_s=200.0, w_meas_deg_s=0.0,
                         points=np.array(WALL_AHEAD), body=BODY, config=CFG, age_s=0.05,
                         latency_s=0.03, hold_s=0.4)
    s_held = replace(_scenario(vm=200.0), hold_s=0.4)
    assert sweep_clearance(s_held, one_period.v_mm_s, 0.0, WALL_AHEAD) < MARGIN - 1.0
    assert held.kind is VerdictKind.SLOWED and 0.0 < held.v_mm_s < one_period.v_mm_s
    assert sweep_clearance(s_held, held.v_mm_s, 0.0, WALL_AHEAD) >= MARGIN - 1.0
    # A hold shorter than the configured one (one period) is not believed.
    short = limit_command(400.0, 0.0, pose=HERE, v_meas_mm_s=200.0, w_meas_deg_s=0.0,
                          points=np.array(WALL_AHEAD), body=BODY, config=CFG, age_s=0.05,
                          latency_s=0.03, hold_s=0.0)
    assert short.v_mm_s == pytest.approx(one_period.v_mm_s)


def test_when_even_a_stop_comes_too_close_the_move_that_keeps_most_is_sent() -> None:
    # Driving at 300 mm/s with a point ahead of the left front corner: braking straight brings
    # the corner to 54 mm; the asked right turn, slowed, swings it away while braking.
    point = [(420.0, 262.0)]
    s = _scenario(vm=300.0, react=0.13)
    stop = sweep_clearance(s, 0.0, 0.0, point)
    assert stop < MARGIN
    verdict = _limit(300.0, -30.0, point, vm=300.0, age=0.1)
    assert verdict.kind is VerdictKind.SLOWED and "the least unsafe" in verdict.reason
    assert verdict.w_deg_s == -30.0 and 0.0 < verdict.v_mm_s < 300.0
    got = sweep_clearance(s, verdict.v_mm_s, verdict.w_deg_s, point)
    assert got > stop + 20.0
    assert verdict.clearance_mm == pytest.approx(got, abs=2.0)
    # Turning toward the point, every candidate does worse than the stop: the stop is sent.
    toward = _limit(300.0, 30.0, point, vm=300.0, age=0.1)
    assert toward.kind is VerdictKind.STOPPED and "in flight" in toward.reason


def test_a_move_is_sent_instead_of_the_stop_only_if_it_surely_keeps_more() -> None:
    # Spinning left at 95 deg/s with a point 118 mm off the right side, near the rear: the
    # rear corner swings into it whatever is sent. Backing slowly looks a millimetre better
    # than the stop on the sweep's usual samples, but is 2 mm worse: the stop is sent.
    point = [(-45.5, -330.5)]
    s = _scenario(wm=95.0, react=0.25)
    stop = sweep_clearance(s, 0.0, 0.0, point)
    assert stop < 0.0 and sweep_clearance(s, -30.0, 0.0, point) < stop - 1.0
    verdict = _limit(-150.0, 0.0, point, wm=95.0, age=0.25, latency=0.0)
    assert verdict.kind is VerdictKind.STOPPED and "in flight" in verdict.reason
    assert verdict.clearance_mm == pytest.approx(stop, abs=1.0)


@pytest.mark.parametrize("off_side_mm", [105.0, 108.0, 111.0])
def test_a_pass_that_keeps_the_margin_between_samples_is_not_slowed(off_side_mm: float) -> None:
    # Driving straight past a point a few mm beyond the margin from the side: the 25 mm samples
    # bound the clearance between them up to 12.5 mm low, and a finer sweep shows the pass
    # keeps the margin; the brute force agrees.
    point = (400.0, -(BODY.width_mm / 2.0 + off_side_mm))
    s = _scenario(vm=300.0)
    assert MARGIN < sweep_clearance(s, 300.0, 0.0, [point]) < MARGIN + 12.5
    verdict = _limit(300.0, 0.0, [point], vm=300.0)
    assert verdict.kind is VerdictKind.NONE, verdict.reason
    assert (verdict.v_mm_s, verdict.w_deg_s) == (300.0, 0.0)
    coarse = replace(CFG, sweep_step_mm=CFG.sweep_step_mm * 5)  # slack 62.5 mm: refined 12.5
    assert _limit(300.0, 0.0, [point], vm=300.0, config=coarse).kind is not VerdictKind.NONE


def test_a_point_just_beyond_the_margin_may_be_passed_closer_than_it_is_now() -> None:
    # 112 mm off the front corner now and 106 mm from the side as the robot passes: within
    # the margin plus the coarse slack, so the samples alone would forbid any approach.
    point = (BODY.front_mm + 35.0, -(BODY.width_mm / 2.0 + 106.0))
    s = _scenario(vm=200.0)
    start = clearance(s, 0.0, 0.0, 0.0, np.array([point]))
    assert MARGIN < start < MARGIN + 12.5
    assert MARGIN < sweep_clearance(s, 200.0, 0.0, [point]) < start
    verdict = _limit(200.0, 0.0, [point], vm=200.0)
    assert verdict.kind is VerdictKind.NONE, verdict.reason
