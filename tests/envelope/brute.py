"""An independent check of the envelope's predicted sweep, by brute force on the emulator's parts.

The robot is driven by the emulator's own motion controller (`sim.kinematics.Drive`: ramps with
the configured deceleration, speeding up as fast as the model assumes, i.e. at once) in 2 ms
steps along exact arcs (`sim.kinematics.integrate_pose`), and the clearance at every step is
the distance from each point to the body polygon of `sim.geometry.body_corners`. Nothing here
comes from `pioneer_bridge.envelope` except the settings it is told to use.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from sim.geometry import body_corners, point_in_polygon, points_polyline_distance
from sim.kinematics import Drive, MotionLimits, integrate_pose

INSTANT = 1e9  # mm/s² and deg/s²: "speeding up at once", as the envelope's model assumes


@dataclass(frozen=True)
class Scenario:
    """Robot state and timing of one limiter call (the same numbers the limiter gets)."""

    x_mm: float = 0.0
    y_mm: float = 0.0
    th_rad: float = 0.0
    v_meas_mm_s: float = 0.0
    w_meas_deg_s: float = 0.0
    react_s: float = 0.0         # age + latency
    hold_s: float = 0.1
    decel_mm_s2: float = 300.0
    rot_decel_deg_s2: float = 100.0
    front_mm: float = 210.0
    rear_mm: float = 301.0
    width_mm: float = 425.0


def clearance(s: Scenario, x: float, y: float, th: float, points: np.ndarray) -> float:
    """Smallest signed distance from the points to the body at (x, y, th): < 0 inside."""
    corners = body_corners(x, y, th, s.front_mm, s.rear_mm, s.width_mm)
    ring = [*corners, corners[0]]
    d = points_polyline_distance(points[:, 0], points[:, 1], ring)
    inside = np.array([point_in_polygon(px, py, corners) for px, py in points])
    return float(np.min(np.where(inside, -d, d)))


def trajectory(s: Scenario, v_cmd: float, w_cmd_deg: float,
               dt: float = 0.002) -> list[tuple[float, float, float]]:
    """Poses every ``dt``: measured speeds for react_s, the command for hold_s, then stop."""
    limits = MotionLimits(max_vel_mm_s=1e6, max_rvel_deg_s=1e6, accel_mm_s2=INSTANT,
                          decel_mm_s2=s.decel_mm_s2, rot_accel_deg_s2=INSTANT,
                          rot_decel_deg_s2=s.rot_decel_deg_s2, abs_max_vel_mm_s=1e6,
                          abs_max_rvel_deg_s=1e6)
    drive = Drive(limits, diff_conv=0.0056)
    drive.enable(True)
    drive.v_mm_s, drive.w_deg_s = s.v_meas_mm_s, s.w_meas_deg_s
    drive.set_vel(s.v_meas_mm_s)
    drive.set_rvel(s.w_meas_deg_s)
    x, y, th, t = s.x_mm, s.y_mm, s.th_rad, 0.0
    poses = [(x, y, th)]
    phases: Sequence[tuple[float, float | None, float | None]] = (
        (s.react_s, None, None), (s.hold_s, v_cmd, w_cmd_deg), (math.inf, 0.0, 0.0))
    for duration, v_target, w_target in phases:
        if v_target is not None and w_target is not None:
            drive.set_vel(v_target)
            drive.set_rvel(w_target)
        end = t + duration
        while t < end - 1e-12:
            if duration == math.inf and drive.v_mm_s == 0.0 and drive.w_deg_s == 0.0:
                return poses
            step = min(dt, end - t)
            v, w = drive.advance(step, math.degrees(th))
            x, y, th = integrate_pose(x, y, th, v, math.radians(w), step)
            t += step
            poses.append((x, y, th))
    return poses


def sweep_clearance(s: Scenario, v_cmd: float, w_cmd_deg: float,
                    points: npt.ArrayLike) -> float:
    """Smallest clearance over the whole brute-force trajectory of the command."""
    pts = np.asarray(points, dtype=float).reshape(-1, 2)
    if not len(pts):
        return math.inf
    return min(clearance(s, x, y, th, pts) for x, y, th in trajectory(s, v_cmd, w_cmd_deg))


def best_clearance(s: Scenario, points: npt.ArrayLike, v_max: float = 400.0,
                   w_max_deg: float = 100.0) -> float:
    """The largest smallest clearance any command on a grid (|v| <= v_max, |w| <= w_max_deg)
    keeps: what the motion in flight leaves to be saved. Slow (a few seconds)."""
    speeds, turns = np.linspace(-v_max, v_max, 17), np.linspace(-w_max_deg, w_max_deg, 9)
    return max(sweep_clearance(s, v, w, points) for v in speeds for w in turns)
