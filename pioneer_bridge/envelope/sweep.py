"""The predicted motion of the body for a candidate command, and its clearance to points.

Motion model (per axis, translation and rotation alike; ``u`` is the axis' speed):

1. *In flight*, for ``react_s`` (the data's age plus the cycle latency): the robot keeps its
   measured speed. Nothing sent now can change this part: the pose is already that old, and the
   command takes that long to reach the wheels.
2. *Command*, for ``hold_s`` (until the next cycle's command can take over): the speed goes to
   the candidate's. Speeding up is taken as instant (the farthest the robot could go);
   slowing down, or reversing, ramps at the deceleration (the firmware ramps, docs/p2os.md §3
   SETA/SETRA), reversing through zero and then at once to the new speed (a speed that reaches
   zero just as the hold ends has not reversed yet: the braking starts from rest).
3. *Braking* to a stop at the deceleration: the stop the next cycle could still command.

The pose is integrated exactly for these piecewise-linear speeds in path length and heading,
each interval between two samples being an arc. The samples are spaced so that no body point
moves more than about ``step_mm`` between two of them (at most 64 samples); each interval
carries the bound on that motion (translation plus rotation times the corner radius), from which
the clearance between samples is bounded (`Sweep.step_mm`).

Everything is in the *start frame*: the body frame of the pose the sweep starts from.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from pioneer_bridge.envelope.body import Body, signed_box_distance

__all__ = ["Motion", "Sweep", "body_clearances", "motion_bound", "ramp", "sweep"]

FloatArray = npt.NDArray[np.float64]

# Sample caps per phase (in flight, command, braking): enough for a few metres of sweep at 25 mm.
_MAX_SAMPLES = (16, 8, 32)


@dataclass(frozen=True, slots=True)
class Motion:
    """The robot's state and braking, shared by every candidate of one cycle."""

    v_mm_s: float          # measured translational speed (+ = forward)
    w_rad_s: float         # measured rotational speed (+ = left)
    react_s: float         # in flight at the measured speeds: data age + cycle latency
    hold_s: float          # the candidate holds this long before braking
    decel_mm_s2: float
    rot_decel_rad_s2: float


@dataclass(frozen=True, slots=True)
class Sweep:
    """Sample poses of C candidates, S samples each, in the start frame."""

    x_mm: FloatArray       # (C, S)
    y_mm: FloatArray       # (C, S)
    th_rad: FloatArray     # (C, S)
    #: (C, S-1): bound on how far any body point moves between samples k and k+1. The
    #: clearance anywhere in between is at least min(c_k, c_k+1) - step / 2 (the distance to a
    #: point changes no faster than the body moves).
    step_mm: FloatArray
    #: (C,): path length of the rotation centre.
    travel_mm: FloatArray


def ramp(u0: npt.ArrayLike, target: npt.ArrayLike, decel: npt.ArrayLike,
         tau: npt.ArrayLike) -> tuple[FloatArray, FloatArray]:
    """Speed and distance covered ``tau`` after being told to go from ``u0`` to ``target``:
    instant when speeding up, ramping at ``decel`` when slowing or reversing (through zero,
    then at once to ``target``). Returns (speed, integral of speed from 0), broadcast."""
    u0a, ca, ta = (np.asarray(a, dtype=float) for a in (u0, target, tau))
    acc = np.asarray(decel, dtype=float)
    same = u0a * ca >= 0.0
    t_ramp = np.where(same, np.maximum(np.abs(u0a) - np.abs(ca), 0.0), np.abs(u0a)) / acc
    slope = np.sign(u0a) * acc
    m = np.minimum(ta, t_ramp)
    covered = (u0a - slope * m / 2.0) * m + ca * (ta - m)
    speed = np.where(ta <= t_ramp, u0a - slope * ta, ca)
    return speed, covered


_GRIDS: dict[int, FloatArray] = {}


def _grid(k: int) -> FloatArray:
    """0, 1/k, ..., 1 (cached: the sweep runs every cycle)."""
    g = _GRIDS.get(k)
    if g is None:
        g = _GRIDS[k] = np.arange(k + 1, dtype=float) / k
    return g


_BRAKING_GRIDS: dict[int, FloatArray] = {}


def _braking_grid(k: int) -> FloatArray:
    """Fractions of a stop's duration at which a linear stop has covered 0, 1/k, ..., 1 of
    its distance: 1 - sqrt(1 - i / k) (cached)."""
    g = _BRAKING_GRIDS.get(k)
    if g is None:
        g = _BRAKING_GRIDS[k] = 1.0 - np.sqrt(1.0 - _grid(k))
    return g


def _samples(motion_bound: float, step_mm: float, cap: int) -> int:
    if not motion_bound > 0.0:
        return 1
    return int(min(cap, max(1, math.ceil(motion_bound / step_mm))))


def motion_bound(motion: Motion, v_mm_s: float, w_rad_s: float, radius_mm: float) -> float:
    """An upper bound on how far any body point moves over the sweep of any command no faster
    than (``v_mm_s``, ``w_rad_s``): the rotation centre's path plus the turn times the corner
    radius ``radius_mm``. A point's clearance cannot shrink by more than this."""
    t = max(motion.react_s, 0.0) + max(motion.hold_s, 0.0)
    top_v = max(abs(motion.v_mm_s), abs(v_mm_s))
    top_w = max(abs(motion.w_rad_s), abs(w_rad_s))
    travel = top_v * t + top_v * top_v / (2.0 * motion.decel_mm_s2)
    turn = top_w * t + top_w * top_w / (2.0 * motion.rot_decel_rad_s2)
    return travel + radius_mm * turn


def sweep(motion: Motion, v_mm_s: npt.ArrayLike, w_rad_s: npt.ArrayLike, body: Body,
          step_mm: float, refine: int = 1) -> Sweep:
    """Sample the body's predicted motion for candidates (v, w) (1-D arrays of length C);
    ``refine`` > 1 divides the step and multiplies the sample caps by it (a closer look).

    Both axes are computed at once as the rows of one array: C rows of translation (mm), then
    C rows of rotation (rad), whose motion bound is the angle times the corner radius. This
    runs every cycle with C = 1 mostly, where numpy's cost is per call, not per element: the
    arithmetic is written to keep the number of calls small.
    """
    cv = np.asarray(v_mm_s, dtype=float).ravel()
    n_c = cv.shape[0]
    radius = body.corner_radius_mm
    target = np.concatenate((cv, np.asarray(w_rad_s, dtype=float).ravel()))[:, None]  # (2C, 1)
    u0 = np.array([motion.v_mm_s] * n_c + [motion.w_rad_s] * n_c)[:, None]
    decel = np.array([motion.decel_mm_s2] * n_c + [motion.rot_decel_rad_s2] * n_c)[:, None]
    weight = np.array([1.0] * n_c + [radius] * n_c)[:, None]
    t1, hold = max(motion.react_s, 0.0), max(motion.hold_s, 0.0)
    step_mm /= refine
    caps = [cap * refine for cap in _MAX_SAMPLES]
    speed0 = np.abs(u0)
    slope0 = np.sign(u0) * decel

    # Phase 1, in flight at the measured speeds.
    rate1 = abs(motion.v_mm_s) + radius * abs(motion.w_rad_s)
    k1 = _samples(rate1 * t1, step_mm, caps[0])
    cov1 = u0 * (t1 * _grid(k1))                                          # (2C, k1+1)

    # Phase 2, the candidate for hold_s (as `ramp`).
    peak_w = np.maximum(speed0, np.abs(target)) * weight
    k2 = _samples(_largest(peak_w[:n_c] + peak_w[n_c:]) * hold, step_mm, caps[1])
    tau2 = hold * _grid(k2)
    t_ramp = np.where(u0 * target >= 0.0, np.maximum(speed0 - np.abs(target), 0.0),
                      speed0) / decel
    m2 = np.minimum(tau2, t_ramp)
    cov2 = (u0 - slope0 * m2 * 0.5) * m2 + target * (tau2 - m2)
    speed2 = np.abs(np.where(tau2 <= t_ramp, u0 - slope0 * tau2, target))

    # Phase 3, braking to a stop from the end of phase 2; each axis stops on its own.
    end = np.where(hold <= t_ramp, u0 - slope0 * hold, target)            # (2C, 1)
    t_stop = np.abs(end) / decel
    t3 = np.maximum(t_stop[:n_c], t_stop[n_c:])                           # (C, 1)
    brake_w = end * end / (2.0 * decel) * weight
    k3 = _samples(_largest(brake_w[:n_c] + brake_w[n_c:]), step_mm, caps[2])
    # Braking intervals shrink in time as the speed falls, so each covers about as much.
    tau3 = np.concatenate((t3, t3)) * _braking_grid(k3)                   # (2C, k3+1)
    m3 = np.minimum(tau3, t_stop)
    cov3 = (end - np.sign(end) * decel * m3 * 0.5) * m3
    speed3 = (np.abs(end) - decel * m3) * weight                          # falls: peak at start

    # Bound on body-point motion per interval: each speed is monotone within an interval.
    peak2 = np.maximum(speed2[:, :-1], speed2[:, 1:]) * weight
    step = np.concatenate((np.full((n_c, k1), rate1 * t1 / k1),
                           (peak2[:n_c] + peak2[n_c:]) * (hold / k2),
                           (speed3[:n_c, :-1] + speed3[n_c:, :-1])
                           * (tau3[:n_c, 1:] - tau3[:n_c, :-1])), axis=1)
    end2 = cov1[:, -1:] + cov2[:, -1:]
    covered = np.concatenate((cov1, cov1[:, -1:] + cov2[:, 1:], end2 + cov3[:, 1:]), axis=1)
    path, heading = covered[:n_c], covered[n_c:]
    dl = path[:, 1:] - path[:, :-1]
    half = (heading[:, 1:] - heading[:, :-1]) * 0.5
    chord = dl * _sinc(half)  # each interval is an arc: its chord, along the mean heading
    mid = heading[:, :-1] + half
    xy = np.zeros((2, n_c, covered.shape[1]))
    np.add.accumulate(chord * np.cos(mid), axis=1, out=xy[0, :, 1:])
    np.add.accumulate(chord * np.sin(mid), axis=1, out=xy[1, :, 1:])
    return Sweep(xy[0], xy[1], heading, step, np.add.reduce(np.abs(dl), axis=1))


def _largest(values: FloatArray) -> float:
    return float(np.maximum.reduce(values, axis=None))


def _sinc(x: FloatArray) -> FloatArray:
    """sin(x) / x (1 at 0): its series where every |x| < 0.25 (error below 1e-8, and a
    quarter of the cost of the guarded division), else the division."""
    if _largest(np.abs(x)) < 0.25:
        x2 = x * x
        return 1.0 - x2 / 6.0 * (1.0 - x2 / 20.0)
    return np.divide(np.sin(x), x, out=np.ones_like(x), where=x != 0.0)


def body_clearances(sw: Sweep, body: Body, points: FloatArray) -> FloatArray:
    """Signed clearance (C, S, N) from the body at every sample pose to start-frame points (N, 2).

    One matrix product turns every point into every sample's body frame, measured from the
    rectangle's centre; the rest is the box distance of `Body.signed_distance`.
    """
    c, s = np.cos(sw.th_rad), np.sin(sw.th_rad)
    rows = np.empty((2,) + c.shape + (3,))
    rows[0, ..., 0] = c
    rows[0, ..., 1] = s
    rows[0, ..., 2] = -(c * sw.x_mm + s * sw.y_mm) - body.center_x_mm
    rows[1, ..., 0] = -s
    rows[1, ..., 1] = c
    rows[1, ..., 2] = s * sw.x_mm - c * sw.y_mm
    homogeneous = np.ones((3, points.shape[0]))
    homogeneous[:2] = points.T
    local = np.abs(rows @ homogeneous)             # (2, C, S, N)
    ex = local[0] - body.half_length_mm
    ey = local[1] - body.width_mm / 2.0
    return signed_box_distance(ex, ey)
