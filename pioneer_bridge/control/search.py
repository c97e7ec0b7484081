"""Closest-point search over the sampled reference (paper eqs 3-12; docs/controller.md).

Each cycle: eta_i = |robot - G_i| over the window [P_b, P_f] only (eq 4), (eta_min, i_min) its
minimum (eq 5), then the window moves: P_b = max(i_min - C1, 0), P_f = min(i_min + C2, N) (eq 7).
G_min goes into the robot frame by eq 9, phi_min = atan2(RY, RX) (eq 10, with atan2 so that the
half-plane is kept), the future point is G_f, f = min(i_min + C3, N) (eq 11), and the
misalignment theta_a = wrap(alpha_f - theta) into (-pi, pi] (eq 12).

What the paper leaves open, and the rules used here:
- Start: the first call searches the whole path (a global search).
- Re-search: when eta_min exceeds ``research_mm`` (the robot is far from the window, e.g. after
  an avoidance manoeuvre) the search runs again forward of the window only, over the points
  whose arc length beyond G_{P_b} is at most 3 |robot - G_{P_b}| + research_mm: a robot that
  went d mm off the path cannot have progressed much more than d along it.
- Progress bound (window and re-search): the search remembers the last *fix* on the path (the
  last cycle whose window minimum was within FIX_MM of the robot: index ``i_fix``) and the
  distance the robot has driven since (the sum of its pose steps, ``driven_mm``). Neither the
  window nor a re-search may go beyond the point whose arc length past G_{i_fix} is
  driven_mm + research_mm: the closest point cannot move along the path much farther than the
  robot moved (research_mm is the margin for the robot being off the path, e.g. inside a curve,
  where the closest point moves faster than the robot). Without it the window of eq 7 slides
  C2 points a cycle towards a closest point up to research_mm away, and a re-search reaches
  3 d + research_mm ahead, whatever the robot did: on a closed path (start = end) a robot
  pushed back near the start halfway round (an avoidance detour across the inside) re-found
  the path at G_N and was declared done without driving the arc in between. The fix needs the
  robot on the path (FIX_MM, one robot radius), not merely within research_mm: a fix taken
  far off would let the window creep on each cycle. The bound never goes below P_b (the window
  keeps at least one point) and is off until the first fix after the start.
- Never backwards: P_b never decreases, so neither the window nor a re-search jumps back along
  the path (on a figure eight the window cannot jump to the other lobe's earlier part).
- Ties in a global search go to the earliest index (within 1e-6 mm) of the minimum (a closed path's
  G_0 and G_N coincide: the robot starts at G_0, not at the end).
- ``refine`` (default config only): G_min is the robot's projection on the two segments beside
  G_{i_min} instead of the sample itself, so eta_min is the true cross-track distance and does
  not ripple with the sampling.
- ``phi_continuous`` (default config only): phi_min is reported as theta_a + wrap(phi - theta_a),
  which can go beyond +-180 deg (the fuzzy input then clips it). Beside the path
  phi - theta_a is about +-90 deg, so this keeps phi continuous when the robot faces away from
  the path: atan2's jump from -180 to +180 would otherwise flip "target to the right" into
  "target to the left" and, in the table's conflict cells (N, P) and (P, N) -> ZE, let the robot
  drive straight away from the path.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from pioneer_bridge.control.config import SearchConfig
from pioneer_bridge.control.trajectory import Trajectory, wrap_angle

TIE_MM = 1e-6
# A window minimum within this of the robot is a fix on the path (progress bound): one robot
# radius (250 mm for a Pioneer 2/3 DX, protocol.robots), well inside research_mm.
FIX_MM = 250.0


@dataclass(frozen=True, slots=True)
class SearchResult:
    """One cycle of the search: the tracking controller's inputs and the window."""

    eta_min_mm: float
    i_min: int
    phi_min_rad: float
    theta_a_rad: float
    rx_mm: float
    ry_mm: float
    x_min_mm: float
    y_min_mm: float
    f: int
    p_b: int
    p_f: int
    global_search: str | None  # "start", "re-search" or None (window only)


def to_robot_frame(dx_mm: float, dy_mm: float, th_rad: float) -> tuple[float, float]:
    """Eq 9: a world-frame offset (dx, dy) expressed in the robot frame (x forward, y left)."""
    c, s = math.cos(th_rad), math.sin(th_rad)
    return dx_mm * c + dy_mm * s, -dx_mm * s + dy_mm * c


class ClosestPointSearch:
    """The windowed search with its state (P_b, P_f); one `step` per robot cycle."""

    def __init__(self, trajectory: Trajectory, config: SearchConfig) -> None:
        self.trajectory = trajectory
        self.config = config
        self.p_b: int | None = None
        self.p_f: int | None = None
        # The last local fix (window minimum within research_mm) and the distance driven since.
        self.i_fix: int | None = None
        self.driven_mm = 0.0
        self._last_xy: tuple[float, float] | None = None
        # The arc length from G_0 to each G_i (for the progress bound).
        self._arc_mm = trajectory.arc_mm()

    def _global(self, x: float, y: float, first: int, last: int | None = None) -> int:
        t = self.trajectory
        stop = t.n + 1 if last is None else last + 1
        d = np.hypot(t.x_mm[first:stop] - x, t.y_mm[first:stop] - y)
        return first + int(np.nonzero(d <= d.min() + TIE_MM)[0][0])

    def _horizon(self, x: float, y: float, first: int) -> int:
        """Last index of a forward re-search from `first` (see the module docstring)."""
        t = self.trajectory
        reach = 3.0 * math.hypot(float(t.x_mm[first]) - x, float(t.y_mm[first]) - y)
        arc = np.cumsum(np.hypot(np.diff(t.x_mm[first:]), np.diff(t.y_mm[first:])))
        return first + int(np.searchsorted(arc, reach + self.config.research_mm, side="right"))

    def _cap(self) -> int:
        """Last index the progress bound allows (module docstring); N before the first fix."""
        if self.i_fix is None:
            return self.trajectory.n
        limit = float(self._arc_mm[self.i_fix]) + self.driven_mm + self.config.research_mm
        return int(np.searchsorted(self._arc_mm, limit, side="right")) - 1

    def step(self, x_mm: float, y_mm: float, th_rad: float) -> SearchResult:
        """Search, move the window, and compute eta_min, phi_min and theta_a for this pose."""
        t, cfg = self.trajectory, self.config
        n = t.n
        reason: str | None = None
        if self._last_xy is not None:
            self.driven_mm += math.hypot(x_mm - self._last_xy[0], y_mm - self._last_xy[1])
        self._last_xy = (x_mm, y_mm)
        if self.p_b is None or self.p_f is None:
            i_min = self._global(x_mm, y_mm, 0)
            reason = "start"
        else:
            lo, cap = self.p_b, max(self._cap(), self.p_b)
            hi = min(self.p_f, cap)
            d = np.hypot(t.x_mm[lo : hi + 1] - x_mm, t.y_mm[lo : hi + 1] - y_mm)
            i_min = lo + int(np.argmin(d))
            d_min = float(d[i_min - lo])
            if d_min > cfg.research_mm:
                i_min = self._global(x_mm, y_mm, lo, min(self._horizon(x_mm, y_mm, lo), cap, n))
                reason = "re-search"
            elif d_min <= FIX_MM:  # a fix on the path: progress is measured from here
                self.i_fix, self.driven_mm = i_min, 0.0
        if reason == "start":
            self.i_fix, self.driven_mm = i_min, 0.0
        floor = 0 if self.p_b is None else self.p_b
        self.p_b = max(floor, i_min - cfg.c1, 0)
        self.p_f = min(i_min + cfg.c2, n)
        xm, ym = float(t.x_mm[i_min]), float(t.y_mm[i_min])
        if cfg.refine:
            xm, ym = self._project(i_min, x_mm, y_mm)
        eta = math.hypot(xm - x_mm, ym - y_mm)
        rx, ry = to_robot_frame(xm - x_mm, ym - y_mm, th_rad)
        f = min(i_min + cfg.c3, n)
        theta_a = wrap_angle(float(t.alpha_rad[f]) - th_rad)
        phi = math.atan2(ry, rx)
        if cfg.phi_continuous:
            phi = theta_a + wrap_angle(phi - theta_a)
        return SearchResult(
            eta_min_mm=eta,
            i_min=i_min,
            phi_min_rad=phi,
            theta_a_rad=theta_a,
            rx_mm=rx,
            ry_mm=ry,
            x_min_mm=xm,
            y_min_mm=ym,
            f=f,
            p_b=self.p_b,
            p_f=self.p_f,
            global_search=reason,
        )

    def _project(self, i: int, x: float, y: float) -> tuple[float, float]:
        """Nearest point to (x, y) on the segments G_{i-1}G_i and G_iG_{i+1}."""
        t = self.trajectory
        best = (float(t.x_mm[i]), float(t.y_mm[i]))
        best_d = math.hypot(best[0] - x, best[1] - y)
        for j in (i - 1, i):
            if j < 0 or j + 1 > t.n:
                continue
            x0, y0 = float(t.x_mm[j]), float(t.y_mm[j])
            dx, dy = float(t.x_mm[j + 1]) - x0, float(t.y_mm[j + 1]) - y0
            den = dx * dx + dy * dy
            if den <= 0.0:
                continue
            u = min(1.0, max(0.0, ((x - x0) * dx + (y - y0) * dy) / den))
            px, py = x0 + u * dx, y0 + u * dy
            d = math.hypot(px - x, py - y)
            if d < best_d:
                best, best_d = (px, py), d
        return best
