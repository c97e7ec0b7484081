"""The predicted motion against the emulator's own drive (tests/envelope/brute.py)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from pioneer_bridge.envelope import Body
from pioneer_bridge.envelope.sweep import Motion, body_clearances, motion_bound, ramp, sweep
from tests.envelope.brute import Scenario, trajectory

BODY = Body(210.0, 301.0, 425.0)


def _motion(s: Scenario) -> Motion:
    return Motion(s.v_meas_mm_s, math.radians(s.w_meas_deg_s), s.react_s, s.hold_s,
                  s.decel_mm_s2, math.radians(s.rot_decel_deg_s2))


CASES = [
    # measured v, w; command v, w: steady, slowing, speeding up, reversing, turning on the spot
    (300.0, 0.0, 300.0, 0.0),
    (400.0, 20.0, 100.0, -30.0),
    (0.0, 0.0, 350.0, 60.0),
    (250.0, -40.0, -150.0, 40.0),
    (0.0, 0.0, 0.0, 90.0),
    (-200.0, 10.0, -200.0, 10.0),
]


@pytest.mark.parametrize(("vm", "wm", "v", "w"), CASES)
def test_the_sweep_ends_where_the_emulators_drive_stops(vm: float, wm: float, v: float,
                                                        w: float) -> None:
    s = Scenario(v_meas_mm_s=vm, w_meas_deg_s=wm, react_s=0.17, hold_s=0.1)
    sw = sweep(_motion(s), [v], [math.radians(w)], BODY, 25.0)
    x, y, th = trajectory(s, v, w, dt=0.0005)[-1]
    assert sw.x_mm[0, -1] == pytest.approx(x, abs=1.0)
    assert sw.y_mm[0, -1] == pytest.approx(y, abs=1.0)
    assert sw.th_rad[0, -1] == pytest.approx(th, abs=math.radians(0.2))


def test_each_candidate_gets_its_own_row() -> None:
    s = Scenario(v_meas_mm_s=200.0, react_s=0.1)
    both = sweep(_motion(s), [200.0, 0.0], [0.0, math.radians(45.0)], BODY, 25.0)
    alone = sweep(_motion(s), [0.0], [math.radians(45.0)], BODY, 25.0)
    assert both.x_mm[1, -1] == pytest.approx(alone.x_mm[0, -1], abs=1e-6)
    assert both.th_rad[1, -1] == pytest.approx(alone.th_rad[0, -1], abs=1e-9)
    assert both.th_rad[0, -1] == 0.0


@pytest.mark.parametrize(("react_s", "step_mm", "capped"), [(0.15, 25.0, False),
                                                            (1.5, 5.0, True)])
def test_the_step_bounds_how_far_the_body_moves_between_samples(react_s: float, step_mm: float,
                                                                capped: bool) -> None:
    s = Scenario(v_meas_mm_s=380.0, w_meas_deg_s=70.0, react_s=react_s)
    sw = sweep(_motion(s), [390.0], [math.radians(-80.0)], BODY, step_mm)
    # Between samples the body moves along an arc; its chord plus the turn at the corner
    # radius never exceeds the bound (with the sample caps binding too).
    r = BODY.corner_radius_mm
    moved = np.hypot(np.diff(sw.x_mm[0]), np.diff(sw.y_mm[0])) + np.abs(np.diff(sw.th_rad[0])) * r
    assert np.all(moved <= sw.step_mm[0] + 1e-9)
    assert (sw.step_mm.max() > step_mm * 1.5) == capped


@pytest.mark.parametrize(("v", "w"), [(400.0, 100.0), (-100.0, -60.0), (0.0, 0.0)])
def test_no_body_point_moves_farther_than_the_motion_bound(v: float, w: float) -> None:
    s = Scenario(v_meas_mm_s=300.0, w_meas_deg_s=30.0, react_s=0.25)
    motion = _motion(s)
    bound = motion_bound(motion, v, math.radians(w), BODY.corner_radius_mm)
    sw = sweep(motion, [v], [math.radians(w)], BODY, 25.0)
    assert np.sum(sw.step_mm) <= bound + 1e-9      # the sum of the per-interval bounds
    c, si = np.cos(sw.th_rad[0]), np.sin(sw.th_rad[0])
    for u, q in [(210.0, 212.5), (210.0, -212.5), (-301.0, 212.5), (-301.0, -212.5)]:
        moved = np.hypot(sw.x_mm[0] + c * u - si * q - u, sw.y_mm[0] + si * u + c * q - q)
        assert float(moved.max()) <= bound


def test_ramp_speeds_up_at_once_and_slows_at_the_deceleration() -> None:
    speed, covered = ramp(100.0, 300.0, 300.0, 0.5)
    assert (float(speed), float(covered)) == (300.0, 150.0)
    speed, covered = ramp(300.0, 0.0, 300.0, 0.5)
    assert float(speed) == pytest.approx(150.0)
    assert float(covered) == pytest.approx(300.0 * 0.5 - 300.0 * 0.25 / 2.0)
    speed, covered = ramp(300.0, -100.0, 300.0, 2.0)  # 1 s to zero (150 mm), then -100 for 1 s
    assert float(speed) == -100.0
    assert float(covered) == pytest.approx(150.0 - 100.0)


def test_a_reversal_that_reaches_zero_as_the_command_ends_has_not_reversed() -> None:
    # 30 mm/s forward, told to back at 396 mm/s: the ramp reaches zero just as the hold ends
    # (0.1 s at 300 mm/s²), so the braking that follows starts from rest, not from -396 mm/s
    # (found by the limiter's property test: the jump made the sweep back 220 mm).
    s = Scenario(v_meas_mm_s=30.0, react_s=0.0, hold_s=0.1)
    sw = sweep(_motion(s), [-396.0], [0.0], BODY, 25.0)
    speed, _ = ramp(30.0, -396.0, 300.0, 0.1)
    assert float(speed) == pytest.approx(0.0, abs=1e-9)
    end_x = trajectory(s, -396.0, 0.0)[-1][0]
    assert sw.x_mm[0, -1] == pytest.approx(end_x, abs=0.5) and sw.x_mm[0, -1] > 0.0


def test_clearances_are_the_signed_distance_to_the_rectangle() -> None:
    sw = sweep(Motion(0.0, 0.0, 0.0, 0.0, 300.0, 1.0), [0.0], [0.0], BODY, 25.0)
    pts = np.array([[310.0, 0.0], [0.0, -312.5], [-401.0, 0.0], [310.0, 312.5], [0.0, 0.0]])
    got = body_clearances(sw, BODY, pts)[0, 0]
    assert got == pytest.approx([100.0, 100.0, 100.0, math.hypot(100.0, 100.0), -210.0])
