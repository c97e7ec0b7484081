"""The limiter: the last word on (v, w) before the commands go out, as ARIA's limiter actions are
(``ArActionLimiterForwards.cpp``, ``ArActionLimiterBackwards.cpp``, ``ArActionLimiterRot.cpp``),
but for the real body rectangle along the predicted motion instead of a box ahead and a radius.

For the commanded (v, w):

1. *Freshness* (`pioneer_bridge.envelope.freshness`): |v| is capped so that the robot can stop
   within the free space last seen in its direction of travel.
2. *Sweep* (`pioneer_bridge.envelope.sweep`): the body is swept over the in-flight motion, the
   command and the braking that would follow; the command is safe when no obstacle point comes
   nearer than ``margin_mm`` to the body anywhere on the sweep. A point *already* nearer than
   the margin (plus the sweep's sampling slack) at the start only has to get no nearer: so the
   robot may always turn or back away from something it is too close to, and never deadlocks.
3. If the command is not safe, candidates are tried, each checked the same way: v and w scaled
   together (the same path, slower; 90 % down to 5 %), the full turn with a slower v, a smaller
   turn at the full v, and a turn on the spot; the one keeping the largest share of the command
   wins (for scales (sv, sw): min(sv, sw), then a little of max(sv, sw); an axis the command
   does not use counts as kept). They are checked best first, in three groups (share >= 0.5,
   >= 0.1, the rest); the first group holding a safe candidate decides. Nothing safe: stop.

A stop cannot undo what is in flight: if even stopping would bring the body within the margin,
the candidate whose sweep keeps the body farthest from the points is sent (a turn away while
the robot brakes can keep more than the stop, which brakes the turn too), or the stop unless
one surely keeps at least 1 mm more: the best few are swept again with a finer step, and a
move's lower bound between samples must beat the stop's sampled clearance. The verdict's
clearance says how close the prediction gets.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from enum import Enum

import numpy as np
import numpy.typing as npt

from pioneer_bridge.envelope.body import Body, PoseLike, to_body_frame
from pioneer_bridge.envelope.config import EnvelopeConfig
from pioneer_bridge.envelope.freshness import free_space, stopping_speed
from pioneer_bridge.envelope.memory import LatestReading
from pioneer_bridge.envelope.sweep import Motion, body_clearances, motion_bound, sweep

__all__ = ["Verdict", "VerdictKind", "limit_command"]

FloatArray = npt.NDArray[np.float64]

#: How much nearer an already-too-close point may get (mm): rounding only.
_NO_NEARER_MM = 1e-3
#: When nothing keeps the margin, how much more clearance (mm) a moving candidate must surely
#: keep than the stop to be sent instead of it.
_BETTER_THAN_STOP_MM = 1.0
#: ... and how many of the best moving candidates are swept again, with the step divided by:
_LEAST_UNSAFE_POOL = 3
_LEAST_UNSAFE_REFINE = 20
#: A candidate that fails only between the sweep's samples is swept again this much finer.
_SLACK_REFINE = 5


class VerdictKind(Enum):
    """What the limiter did to the command."""

    NONE = "none"                  # passed unchanged
    SLOWED = "slowed"              # v cut (w with it, or a turn on the spot instead)
    STOPPED = "stopped"            # v = w = 0 for a moving command
    TURN_LIMITED = "turn limited"  # w cut more than v
    BACKED_OFF = "backed off"      # straight back instead of a forward command kept stopped


@dataclass(frozen=True, slots=True)
class Verdict:
    """The command to send and why."""

    v_mm_s: float
    w_deg_s: float
    kind: VerdictKind
    reason: str
    #: Predicted smallest body-to-point clearance over the sweep of the returned command: the
    #: sampled sweep's for points near enough to be swept, and for the others their clearance
    #: now less the most the body can move (a lower bound); inf: no point within reach; nan:
    #: not computed (envelope off, bad input).
    clearance_mm: float
    #: Obstacle points within reach of the sweep (the ones considered).
    points: int


@dataclass(frozen=True, slots=True)
class _Checked:
    safe: npt.NDArray[np.bool_]      # (C,)
    clearance: FloatArray            # (C,) the smallest sampled clearance
    bound: FloatArray                # (C,) a lower bound on the clearance between samples too
    worst: str                       # what makes the first candidate unsafe ("" if safe)


def limit_command(v_mm_s: float, w_deg_s: float, *, pose: PoseLike, v_meas_mm_s: float,
                  w_meas_deg_s: float, points: npt.ArrayLike, body: Body,
                  config: EnvelopeConfig, age_s: float, latency_s: float,
                  latest: Sequence[LatestReading | None] = (),
                  hold_s: float | None = None) -> Verdict:
    """Limit the command (``v_mm_s``, ``w_deg_s``; + = forward, left) for the robot at ``pose``
    (world, as old as ``age_s``) moving at the measured speeds, among world obstacle ``points``
    (N, 2), with commands taking ``latency_s`` to reach the robot. ``latest`` (the memory's
    newest reading per sonar) feeds the freshness limit; empty: no freshness limit.
    ``hold_s`` is how long the command stays in force before braking (None: the configured
    ``hold_s``, one SIP period); over a lossy link, until the next SIP that arrives."""
    asked_hold = config.hold_s if hold_s is None else hold_s
    bad = _bad_input(v_mm_s=v_mm_s, w_deg_s=w_deg_s, x_mm=pose.x_mm, y_mm=pose.y_mm,
                     th_rad=pose.th_rad, v_meas_mm_s=v_meas_mm_s, w_meas_deg_s=w_meas_deg_s,
                     age_s=age_s, latency_s=latency_s, hold_s=asked_hold)
    if bad:
        return Verdict(0.0, 0.0, VerdictKind.STOPPED, f"bad input: {bad}", math.nan, 0)
    pts = np.asarray(points, dtype=float).reshape(-1, 2)
    pts = pts[np.isfinite(pts).all(axis=1)]
    if not config.enabled:
        return Verdict(v_mm_s, w_deg_s, VerdictKind.NONE, "envelope off", math.nan, 0)
    hold = max(asked_hold, config.hold_s)  # never under one SIP period
    motion = Motion(v_meas_mm_s, math.radians(w_meas_deg_s), age_s + latency_s, hold,
                    config.decel_mm_s2, math.radians(config.rot_decel_deg_s2))
    notes: list[str] = []
    v = _freshness_cap(v_mm_s, pose, body, config, motion, latest, notes)
    w = math.radians(w_deg_s)
    # No body point moves farther than `moved` over the sweep of any candidate (none is faster
    # than (v, w)), so a point whose clearance now exceeds the margin by that much is safe from
    # all of them, and only the others are swept.
    moved = motion_bound(motion, v, w, body.corner_radius_mm)
    reach = body.corner_radius_mm + moved + config.margin_mm
    d2 = (pts[:, 0] - pose.x_mm) ** 2 + (pts[:, 1] - pose.y_mm) ** 2
    local = to_body_frame(pose, pts[d2 < reach * reach])
    now = body.signed_distance(local[:, 0], local[:, 1])
    swept = now < config.margin_mm + moved
    spared = float(np.minimum.reduce(now[~swept], initial=math.inf)) - moved
    considered = int(local.shape[0])
    if not swept.any():
        return _verdict(v_mm_s, w_deg_s, v, w_deg_s, notes, spared, considered)
    local = local[swept]

    first = _check(np.array([[v, w]]), local, motion, body, config)
    if first.safe[0] or v == w == 0.0:  # a stop cannot be limited further
        return _verdict(v_mm_s, w_deg_s, v, w_deg_s, notes,
                        min(float(first.clearance[0]), spared), considered)

    # Best first: candidates in groups of falling share of the command kept; the first group
    # with a safe one decides (each check costs about the same for up to ten candidates).
    tried: list[tuple[_Candidate, float]] = []
    for cands in _candidate_groups(v, w):
        checked = _check(_commands(cands, v, w), local, motion, body, config)
        tried += zip(cands, checked.clearance.tolist(), strict=True)
        best = _best(cands, checked.safe, v, w)
        if best is not None:
            break
    if best is None:
        stop = len(cands) - 1
        stop_clear = float(checked.clearance[stop])
        if checked.safe[stop]:
            notes.append(f"stopped: {first.worst}")
            return _verdict(v_mm_s, w_deg_s, 0.0, 0.0, notes, min(stop_clear, spared),
                            considered)
        # Even a stop comes within the margin: what is in flight decides.
        least, least_clear, stop_clear = _least_unsafe(tried, v, w, local, motion, body, config)
        if least is None:
            notes.append(f"stopped, but the motion in flight already comes within the margin "
                         f"({stop_clear:.0f} mm): {first.worst}")
            return _verdict(v_mm_s, w_deg_s, 0.0, 0.0, notes, min(stop_clear, spared),
                            considered)
        notes.append(f"{least.label()}, the least unsafe ({least_clear:.0f} mm; stopped: "
                     f"{stop_clear:.0f} mm): {first.worst}")
        lv, lw = least.scales
        return _verdict(v_mm_s, w_deg_s, lv * v, lw * w_deg_s, notes,
                        min(least_clear, spared), considered)
    chosen = cands[best]
    notes.append(f"{chosen.label()}: {first.worst}")
    sv, sw = chosen.scales
    return _verdict(v_mm_s, w_deg_s, sv * v, sw * w_deg_s, notes,
                    min(float(checked.clearance[best]), spared), considered)


def _commands(cands: list[_Candidate], v: float, w: float) -> FloatArray:
    return np.array([c.command(v, w) for c in cands], dtype=float)


def _bad_input(**values: float) -> str:
    for name, value in values.items():
        if not math.isfinite(value):
            return f"{name} = {value!r}"
    for name in ("age_s", "latency_s", "hold_s"):
        if values[name] < 0.0:
            return f"{name} = {values[name]!r} < 0"
    return ""


def _freshness_cap(v: float, pose: PoseLike, body: Body, config: EnvelopeConfig,
                   motion: Motion, latest: Sequence[LatestReading | None],
                   notes: list[str]) -> float:
    if v == 0.0 or not latest:
        return v
    forward = v > 0.0
    seen = free_space(latest, pose, body, forward)
    if seen is None:
        return v
    toward = motion.v_mm_s if forward else -motion.v_mm_s
    cap = stopping_speed(seen.free_mm - config.margin_mm, v0_mm_s=toward,
                         react_s=motion.react_s, hold_s=motion.hold_s,
                         decel_mm_s2=motion.decel_mm_s2)
    if abs(v) <= cap:
        return v
    side = "ahead" if forward else "behind"
    notes.append(f"free {max(seen.free_mm, 0.0):.0f} mm {side} (sonar {seen.sonar}): "
                 f"|v| <= {cap:.0f} mm/s")
    return math.copysign(cap, v)


def _check(cands: FloatArray, local: FloatArray, motion: Motion, body: Body,
           config: EnvelopeConfig, refine: int = 1) -> _Checked:
    """Which candidates (C, 2: v mm/s, w rad/s) are safe among start-frame points ``local``."""
    sw = sweep(motion, cands[:, 0], cands[:, 1], body, config.sweep_step_mm, refine)
    clear = body_clearances(sw, body, local)                                # (C, S, N)
    # Plain ufunc reductions: at these sizes ndarray.min / .max cost more than the arithmetic.
    slack = np.maximum.reduce(sw.step_mm, axis=1) / 2.0                     # (C,)
    start = clear[0, 0]                                                     # (N,)
    lowest = np.minimum.reduce(clear, axis=1)                               # (C, N)
    between = np.minimum.reduce(np.minimum(clear[:, :-1], clear[:, 1:])
                                - sw.step_mm[:, :, None] / 2.0, axis=1)     # (C, N)
    close = start < config.margin_mm + slack[:, None]
    no_nearer = lowest >= start - _NO_NEARER_MM
    ok = np.where(close, no_nearer, between >= config.margin_mm)
    safe = np.logical_and.reduce(ok, axis=1)
    checked = _Checked(safe, np.minimum.reduce(lowest, axis=1),
                       np.minimum.reduce(between, axis=1),
                       "" if safe[0] else _describe(local, start, lowest[0], between[0], close[0],
                                                    config.margin_mm))
    if refine != 1:
        return checked
    # A candidate whose samples all keep the margin (or, from a point already within it, come
    # no nearer) fails only on the slack between them, up to half a step (12.5 mm of a 25 mm
    # step), by which a point within the margin plus that slack counts as close: a finer sweep
    # of it decides.
    within = start < config.margin_mm
    doubtful = ~safe & np.logical_and.reduce(
        np.where(within, no_nearer, lowest >= config.margin_mm), axis=1)
    if not doubtful.any():
        return checked
    closer = _check(cands[doubtful], local, motion, body, config, _SLACK_REFINE)
    safe, clearance, bound = checked.safe.copy(), checked.clearance.copy(), checked.bound.copy()
    safe[doubtful], clearance[doubtful], bound[doubtful] = (closer.safe, closer.clearance,
                                                            closer.bound)
    worst = checked.worst if not doubtful[0] else closer.worst
    return _Checked(safe, clearance, bound, worst)


def _least_unsafe(tried: list[tuple[_Candidate, float]], v: float, w: float, local: FloatArray,
                  motion: Motion, body: Body, config: EnvelopeConfig
                  ) -> tuple[_Candidate | None, float, float]:
    """When even the stop comes within the margin: the moving candidate that surely keeps the
    body farther from the points than the stop, its clearance and the stop's (both sampled on
    the finer sweep); (None, nan, stop's): send the stop.

    The samples can miss a sweep's closest approach by up to half a step, enough to rank two
    close candidates the wrong way round. So the few best are swept again with a finer step,
    and a move is only sent if its lower bound (`Sweep.step_mm`) beats by `_BETTER_THAN_STOP_MM`
    the stop's smallest sampled clearance, which the stop's true one cannot exceed."""
    moving = sorted((t for t in tried if t[0].family is not _STOP), key=lambda t: -t[1])
    pool = [c for c, _ in moving[:_LEAST_UNSAFE_POOL]] + [_Candidate(_STOP, 0.0)]
    checked = _check(_commands(pool, v, w), local, motion, body, config, _LEAST_UNSAFE_REFINE)
    stop_clear = float(checked.clearance[-1])
    j = int(np.argmax(checked.bound[:-1]))  # never empty: a moving command has scaled ones
    if checked.bound[j] < stop_clear + _BETTER_THAN_STOP_MM:
        return None, math.nan, stop_clear
    return pool[j], float(checked.clearance[j]), stop_clear


def _describe(near: FloatArray, start: FloatArray, lowest: FloatArray, between: FloatArray,
              close: npt.NDArray[np.bool_], margin: float) -> str:
    """Which point stops the command, in words (robot frame: x ahead, y left)."""
    shortfall = np.where(close, start - lowest, margin - between)
    j = int(np.argmax(shortfall))
    x, y = near[j]
    if close[j]:
        return (f"a point at ({x:+.0f}, {y:+.0f}) mm, already {start[j]:.0f} mm from the body, "
                f"would come nearer")
    return (f"a point at ({x:+.0f}, {y:+.0f}) mm would come within {max(between[j], 0.0):.0f} "
            f"mm of the body (margin {margin:.0f})")


@dataclass(frozen=True, slots=True)
class _Family:
    label: str       # with {s}: the varying fraction in per cent
    v: float | None  # fixed scale of v, None: varies
    w: float | None  # fixed scale of w, None: varies
    grid: tuple[float, ...]


_SCALED = _Family("v, w at {s:.0f}%", None, None,
                  (0.9, 0.8, 0.7, 0.6, 0.5, 0.4, 0.3, 0.2, 0.1, 0.05))
_TURN_KEPT = _Family("v at {s:.0f}%, full turn", None, 1.0, (0.75, 0.5, 0.25))
_SMALLER_TURN = _Family("full v, turn at {s:.0f}%", 1.0, None, (0.75, 0.5, 0.25, 0.0))
_ON_SPOT = _Family("turn on the spot at {s:.0f}%", 0.0, None, (1.0, 0.5, 0.2))
_STOP = _Family("stopped", 0.0, 0.0, (0.0,))
#: Where the groups of `_candidate_groups` split, by the share of the command kept.
_GROUP_FLOORS = (0.5, 0.1, -1.0)


@dataclass(frozen=True, slots=True)
class _Candidate:
    family: _Family
    s: float

    @property
    def scales(self) -> tuple[float, float]:
        f = self.family
        return (self.s if f.v is None else f.v), (self.s if f.w is None else f.w)

    def command(self, v: float, w: float) -> tuple[float, float]:
        sv, sw = self.scales
        return sv * v, sw * w

    def label(self) -> str:
        return self.family.label.format(s=self.s * 100.0)


def _candidate_groups(v: float, w: float) -> list[list[_Candidate]]:
    """What to try when the command is unsafe, best first, in groups; the stop comes last."""
    families = [_SCALED]
    if v != 0.0 and w != 0.0:
        families += [_TURN_KEPT, _SMALLER_TURN, _ON_SPOT]
    cands = [_Candidate(f, s) for f in families for s in f.grid]
    cands.sort(key=lambda c: -_score(c, v, w))
    groups: list[list[_Candidate]] = []
    upper = math.inf
    for floor in _GROUP_FLOORS:
        groups.append([c for c in cands if floor <= _score(c, v, w) < upper])
        upper = floor
    groups[-1].append(_Candidate(_STOP, 0.0))
    return [g for g in groups if g]


def _score(c: _Candidate, v: float, w: float) -> float:
    """Share of the command a candidate keeps: min of the kept scales, then a little of the
    max; an axis the command does not use counts as kept. The stop keeps nothing."""
    if c.family is _STOP:
        return 0.0
    sv, sw = c.scales
    kv, kw = (sv if v != 0.0 else 1.0), (sw if w != 0.0 else 1.0)
    return min(kv, kw) + 0.01 * max(kv, kw)


def _best(cands: list[_Candidate], safe: npt.NDArray[np.bool_], v: float,
          w: float) -> int | None:
    """The safe candidate keeping most of the command (never the stop); None if none is."""
    best: int | None = None
    for i, c in enumerate(cands):
        if safe[i] and c.family is not _STOP and (
                best is None or _score(c, v, w) > _score(cands[best], v, w)):
            best = i
    return best


def _verdict(v_cmd: float, w_cmd_deg: float, v: float, w: float, notes: list[str],
             clearance: float, points: int) -> Verdict:
    if v == v_cmd and w == w_cmd_deg:
        return Verdict(v_cmd, w_cmd_deg, VerdictKind.NONE, "", clearance, points)
    if v == 0.0 and w == 0.0:
        kind = VerdictKind.STOPPED
    else:
        kv = abs(v) / abs(v_cmd) if v_cmd != 0.0 else 1.0
        kw = abs(w) / abs(w_cmd_deg) if w_cmd_deg != 0.0 else 1.0
        kind = VerdictKind.TURN_LIMITED if kw < kv else VerdictKind.SLOWED
    return Verdict(v, w, kind, "; ".join(notes), clearance, points)
