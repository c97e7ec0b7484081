"""The navigator: closest-point search + supervisor + the two fuzzy controllers, one call a cycle.

Pure: no I/O, no clock, no asyncio. State (the search window, the supervisor's mode, "done") is
held by the object; everything else comes in with `NavInput` and goes out with `NavOutput`.

Each cycle:
1. sonar ranges of the front ring (ARIA order 0..7, mm; None = no reading yet or out of range,
   taken as ``no_reading_mm``) are reduced to the right / front / left groups by bearing (eq 14
   read by bearing, docs/controller.md, Design choices), the poses coming from `protocol.robots`;
   With ``[supervisor] known_map`` the switch between the controllers takes its distances
   without the readings the known map explains (obstacles the planner routed around); the
   avoidance controller and the passage rule see every reading;
2. the search gives eta_min, phi_min, theta_a (eqs 3-12);
3. both controllers are evaluated (one compiled call), the supervisor picks one (eqs 13-15);
4. no rule fired in the active controller -> mode "stop", v = w = 0 (never "midpoint");
5. the end of the path (tolerance T = ``goal.tolerance_mm``; `along` and `lateral` are the
   robot's offset from G_N along and across the path's final direction): mode "done" (latched,
   v = w = 0) when i_min = N and either |robot - G_N| <= T, or the robot went past G_N through
   the end gate since the previous cycle: its step from the previous pose crosses the line
   along = 0 (from along < 0 to along >= 0) at |lateral| <= T, i.e. through the tolerance
   circle's diameter across the path's end (a fast approach or a long cycle can carry the
   robot over the circle in one step; the robot did pass within T of G_N, so this agrees with
   the benchmark's completion rule, "within 200 mm of G_N", up to one step);
   i_min = N itself needs progress along the path (the search's window, or a re-search bounded
   by the distance driven: see `pioneer_bridge.control.search`), so a closed path's start,
   which coincides with G_N, is not its end;
6. past the end (i_min = N, along >= 0) but outside that band (the robot missed G_N sideways,
   typically just after an avoidance manoeuvre): the path gives no more guidance (phi and
   theta_a would point behind), so the tracking controller is steered at G_N itself:
   eta = |G_N - robot| and theta_a = phi = the bearing of G_N (eq 10 with atan2);
7. the first such cycle starts a budget: if the robot is not done within MISS_MAX_CYCLES cycles
   or after driving MISS_DISTANCE_FACTOR x (its distance to G_N at that first cycle) +
   MISS_MARGIN_MM, the navigator gives up: mode "stop" with the stop END_MISSED
   ("end of path missed"), latched, v = w = 0. The budget is never reset (a robot orbiting G_N
   stops too); it only runs once the end has been missed.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Sequence
from functools import lru_cache

import numpy as np
import numpy.typing as npt

from pioneer_bridge.control.config import ControllerConfig, FuzzyConfig, GroupsConfig
from pioneer_bridge.control.fuzzy import CompiledFuzzy, FuzzySystem
from pioneer_bridge.control.rules import avoidance_system, tracking_system
from pioneer_bridge.control.search import ClosestPointSearch, SearchResult, to_robot_frame
from pioneer_bridge.control.supervisor import Supervisor
from pioneer_bridge.control.trajectory import Trajectory
from pioneer_bridge.control.types import Mode, NavInput, NavOutput, Stop, StopReason

FloatArray = npt.NDArray[np.float64]

END_MISSED = StopReason.END_MISSED
#: The sonars whose bearing is within this of the axis look down a passage (the supervisor's
#: passage rule): on a Pioneer 2 the two at +-10 deg.
AHEAD_DEG = 15.0
# The budget after the end was missed (rule 7): about 30 s at the 10 Hz SIP rate, or a drive
# back to G_N over a few times the miss distance (a U-turn and the way back) plus one metre.
MISS_MAX_CYCLES = 300
MISS_DISTANCE_FACTOR = 3.0
MISS_MARGIN_MM = 1000.0


class DualEvaluator:
    """Both controllers compiled for batched evaluation (one numpy pass when they share the
    inference kind). `evaluate(tracking (B, 3), avoidance (B, 3))` returns
    (tracking (B, 2) [v_mm_s, w_deg_s], avoidance (B, 2), fired (B, 2) [tracking, avoidance])."""

    def __init__(self, tracking: FuzzySystem, avoidance: FuzzySystem) -> None:
        self.tracking, self.avoidance = tracking, avoidance
        same = (tracking.inference, tracking.n_samples) == (
            avoidance.inference,
            avoidance.n_samples,
        )
        self._joint = CompiledFuzzy([tracking, avoidance]) if same else None
        self._each = None if same else (CompiledFuzzy(tracking), CompiledFuzzy(avoidance))

    def evaluate_row(self, row: FloatArray) -> tuple[FloatArray, npt.NDArray[np.bool_]]:
        """(B, 6) inputs [eta, theta_a, phi, right, front, left] -> (B, 4) outputs
        [v_track, w_track, v_avoid, w_avoid] and fired (B, 2): the one-robot fast path."""
        if self._joint is not None:
            return self._joint.evaluate(row)
        to, ao, fired = self.evaluate(row[:, :3], row[:, 3:])
        return np.concatenate([to, ao], axis=1), fired

    def evaluate(
        self, tracking_x: npt.ArrayLike, avoidance_x: npt.ArrayLike
    ) -> tuple[FloatArray, FloatArray, npt.NDArray[np.bool_]]:
        """Evaluate both controllers for a batch of robots."""
        tx = np.atleast_2d(np.asarray(tracking_x, dtype=np.float64))
        ax = np.atleast_2d(np.asarray(avoidance_x, dtype=np.float64))
        if self._joint is not None:
            out, fired = self._joint.evaluate(np.concatenate([tx, ax], axis=1))
            return out[:, :2], out[:, 2:], fired
        assert self._each is not None
        (to, tf), (ao, af) = self._each[0].evaluate(tx), self._each[1].evaluate(ax)
        return to, ao, np.concatenate([tf, af], axis=1)


@lru_cache(maxsize=16)
def _evaluator(tracking: FuzzyConfig, avoidance: FuzzyConfig) -> DualEvaluator:
    return DualEvaluator(tracking_system(tracking), avoidance_system(avoidance))


def dual_evaluator(config: ControllerConfig) -> DualEvaluator:
    """The (cached) compiled evaluator of a configuration's two controllers."""
    return _evaluator(config.tracking, config.avoidance)


def group_indices(model: str, groups: GroupsConfig) -> tuple[tuple[int, ...], ...]:
    """Front-ring sonar indices of the right, front and left groups, by bearing.

    The poses come from `protocol.robots` (docs/p2os.md §6.2); on a Pioneer 2 this gives right =
    (5, 6, 7) at -30/-50/-90 deg, front = (2, 3, 4, 5), left = (0, 1, 2).
    """
    from protocol.robots import robot_params

    poses = robot_params(model).front_sonar_poses
    out = []
    for lo, hi in (groups.right_deg, groups.front_deg, groups.left_deg):
        idx = tuple(i for i, p in enumerate(poses) if lo <= p.th_deg <= hi)
        if not idx:
            raise ValueError(f"no front sonar of {model!r} has a bearing in [{lo}, {hi}] deg")
        out.append(idx)
    return tuple(out)


def ahead_indices(model: str) -> tuple[int, ...]:
    """Front-ring sonars that look straight ahead: bearing within `AHEAD_DEG` (P2: 3 and 4)."""
    from protocol.robots import robot_params

    poses = robot_params(model).front_sonar_poses
    return tuple(i for i, p in enumerate(poses) if abs(p.th_deg) <= AHEAD_DEG)


#: In a passage the robot turns toward the path's direction at this rate per degree of
#: misalignment (deg/s per deg: 1 /s) ...
PASSAGE_ALIGN_PER_S = 1.0
#: ... plus the centring term, and at most this fast either way (deg/s).
PASSAGE_TURN_MAX_DEG_S = 20.0
#: Front-ring sonars that look sideways (bearing at least this far off the axis, deg): they give
#: the room beside the body in a passage.
SIDE_DEG = 45.0


def side_sonars(model: str) -> tuple[tuple[int, float, float], ...]:
    """(index, mount y mm, bearing rad) of the front-ring sonars looking sideways (P2: 0, 1, 6,
    7)."""
    from protocol.robots import robot_params

    poses = robot_params(model).front_sonar_poses
    return tuple((i, p.y_mm, math.radians(p.th_deg)) for i, p in enumerate(poses)
                 if abs(p.th_deg) >= SIDE_DEG)


def _half_width_mm(model: str) -> float:
    from protocol.robots import robot_params

    return robot_params(model).width_mm / 2.0


def side_room_mm(ranges: Sequence[float], sides: Sequence[tuple[int, float, float]],
                 half_width_mm: float) -> tuple[float, float]:
    """(right, left) room beside the body: of the sideways sonars' echoes, the smallest lateral
    distance from the body's side (mm; inf without an echo on that side)."""
    right = left = math.inf
    for i, y_mm, bearing in sides:
        lateral = y_mm + ranges[i] * math.sin(bearing)  # + = left of the robot's axis
        if lateral > 0.0:
            left = min(left, lateral - half_width_mm)
        else:
            right = min(right, -lateral - half_width_mm)
    return right, left


def passage_turn_deg_s(theta_a_rad: float, room_mm: tuple[float, float],
                       centring: float) -> float:
    """The turn in a passage: along the path's direction (theta_a), and toward the side with
    more room, ``centring`` deg/s per mm of the difference from the middle."""
    right, left = room_mm
    off_centre = (left - right) / 2.0 if math.isfinite(left) and math.isfinite(right) else 0.0
    w = PASSAGE_ALIGN_PER_S * math.degrees(theta_a_rad) + centring * off_centre
    return max(-PASSAGE_TURN_MAX_DEG_S, min(PASSAGE_TURN_MAX_DEG_S, w))


class Navigator:
    """Search + supervisor + controllers for one robot following one trajectory."""

    def __init__(self, config: ControllerConfig, trajectory: Trajectory) -> None:
        self.config = config
        self.trajectory = trajectory
        self.search = ClosestPointSearch(trajectory, config.search)
        self.supervisor = Supervisor(config.supervisor)
        self.evaluator = dual_evaluator(config)
        self.groups = group_indices(config.robot_model, config.groups)
        self.ahead = ahead_indices(config.robot_model)
        self.sides = side_sonars(config.robot_model)
        self.half_width_mm = _half_width_mm(config.robot_model)
        self.side_room_mm = (math.inf, math.inf)  # this cycle's (right, left), once prepared
        # This cycle's, once prepared: the groups of the unforeseen obstacles' readings (all of
        # them without ``known_map``) and the range straight ahead.
        far = config.supervisor.no_reading_mm
        self.switch_groups_mm: tuple[float, float, float] = (far, far, far)
        self.ahead_mm = far
        self.done = False
        self.missed = False  # latched: the end was missed and the budget is spent (rule 7)
        self.miss_cycles = 0  # cycles since the end was first missed
        self.miss_driven_mm = 0.0  # distance driven since then
        self.miss_budget_mm: float | None = None  # None until the end is missed
        self._last_xy: tuple[float, float] | None = None  # this cycle's pose, once prepared
        self._prev_xy: tuple[float, float] | None = None  # the previous cycle's pose
        self.last_v_mm_s: float | None = None  # the previous cycle's forward command

    # -- the three phases, split so that many robots can share one batched evaluation ------
    def prepare(self, inp: NavInput) -> tuple[SearchResult, tuple[float, float, float]]:
        """Search and group the sonars: the controllers' inputs for this cycle."""
        far = self.config.supervisor.no_reading_mm
        sonar = list(inp.sonar_mm) if inp.sonar_mm is not None else []
        explained = (list(inp.sonar_explained) if self.config.supervisor.known_map
                     and inp.sonar_explained is not None else [])
        ranges = [far] * 8
        for i, r in enumerate(sonar[:8]):
            if r is not None and math.isfinite(r) and r >= 0.0:
                ranges[i] = min(float(r), far)
        # Known obstacles (the reference already keeps clear of them) do not switch.
        unforeseen = [far if i < len(explained) and explained[i] else r
                      for i, r in enumerate(ranges)]
        g = tuple(min(ranges[i] for i in idx) for idx in self.groups)
        right, front, left = (min(unforeseen[i] for i in idx) for idx in self.groups)
        self.switch_groups_mm = (right, front, left)
        self.ahead_mm = min(ranges[i] for i in self.ahead)
        self.side_room_mm = side_room_mm(ranges, self.sides, self.half_width_mm)
        result = self.search.step(inp.x_mm, inp.y_mm, inp.th_rad)
        if self._last_xy is not None and self.miss_budget_mm is not None:
            self.miss_driven_mm += math.hypot(
                inp.x_mm - self._last_xy[0], inp.y_mm - self._last_xy[1]
            )
        self._prev_xy, self._last_xy = self._last_xy, (inp.x_mm, inp.y_mm)
        if self.miss_budget_mm is not None:
            self.miss_cycles += 1
        if self._past_end(inp, result) and not self._at_end(inp, result):
            if self.miss_budget_mm is None:
                xn, yn, _ = self.trajectory.point(self.trajectory.n)
                d0 = math.hypot(inp.x_mm - xn, inp.y_mm - yn)
                self.miss_budget_mm = MISS_DISTANCE_FACTOR * d0 + MISS_MARGIN_MM
            result = self._seek_goal(inp, result)
        return result, (g[0], g[1], g[2])

    def _seek_goal(self, inp: NavInput, result: SearchResult) -> SearchResult:
        xn, yn, _ = self.trajectory.point(self.trajectory.n)
        rx, ry = to_robot_frame(xn - inp.x_mm, yn - inp.y_mm, inp.th_rad)
        bearing = math.atan2(ry, rx)
        return dataclasses.replace(
            result,
            eta_min_mm=math.hypot(rx, ry),
            phi_min_rad=bearing,
            theta_a_rad=bearing,
            rx_mm=rx,
            ry_mm=ry,
            x_min_mm=xn,
            y_min_mm=yn,
        )

    @staticmethod
    def features(
        result: SearchResult, groups: tuple[float, float, float]
    ) -> tuple[list[float], list[float]]:
        """(tracking inputs [eta_mm, theta_a_deg, phi_min_deg], avoidance inputs [r, f, l])."""
        tracking = [
            result.eta_min_mm,
            math.degrees(result.theta_a_rad),
            math.degrees(result.phi_min_rad),
        ]
        return tracking, list(groups)

    def finish(
        self,
        inp: NavInput,
        result: SearchResult,
        groups: tuple[float, float, float],
        tracking_out: Sequence[float],
        avoidance_out: Sequence[float],
        fired: Sequence[bool],
    ) -> NavOutput:
        """Supervisor, stop and done rules: the command of this cycle."""
        # Without a measured speed, the last command is the estimate (time to collision).
        speed = self.last_v_mm_s if inp.v_mm_s is None else inp.v_mm_s
        state = self.supervisor.step(self.switch_groups_mm, speed, ahead_mm=self.ahead_mm,
                                     sides_mm=groups)
        mode = Mode(state.mode)
        stop: Stop | None = None
        if mode is Mode.TRACK:
            v, w, ok = tracking_out[0], tracking_out[1], fired[0]
            centring = self.config.supervisor.passage_centring
            if centring > 0.0 and state.in_passage:
                w = passage_turn_deg_s(result.theta_a_rad, self.side_room_mm, centring)
        else:
            v, w, ok = avoidance_out[0], avoidance_out[1], fired[1]
        if not ok or not (math.isfinite(v) and math.isfinite(w)):
            mode, stop, v, w = Mode.STOP, Stop(StopReason.NO_RULE, f"in {state.mode}"), 0.0, 0.0
        if not self.done and not self.missed and self._at_end(inp, result):
            self.done = True
        if (
            not self.done
            and not self.missed
            and self.miss_budget_mm is not None
            and (self.miss_cycles >= MISS_MAX_CYCLES or self.miss_driven_mm > self.miss_budget_mm)
        ):
            self.missed = True
        if self.done:
            mode, v, w = Mode.DONE, 0.0, 0.0
        elif self.missed:
            mode, stop, v, w = Mode.STOP, Stop(END_MISSED), 0.0, 0.0
        self.last_v_mm_s = float(v)
        return NavOutput(
            v_mm_s=float(v),
            w_deg_s=float(w),
            mode=mode,
            stop=stop,
            eta_min_mm=result.eta_min_mm,
            phi_min_deg=math.degrees(result.phi_min_rad),
            theta_a_deg=math.degrees(result.theta_a_rad),
            i_min=result.i_min,
            switch_reason=state.switch_reason,
            groups_mm=groups,
            switches=state.switches,
            global_search=result.global_search,
            to_go_mm=max(0, self.trajectory.n - result.i_min) * self.trajectory.spacing_mm,
        )

    def _past_end(self, inp: NavInput, result: SearchResult) -> bool:
        """i_min = N and the robot beyond G_N along the path's final direction."""
        t = self.trajectory
        if result.i_min != t.n:
            return False
        xn, yn, an = t.point(t.n)
        return (inp.x_mm - xn) * math.cos(an) + (inp.y_mm - yn) * math.sin(an) >= 0.0

    def _at_end(self, inp: NavInput, result: SearchResult) -> bool:
        """Rule 5: i_min = N and within tolerance of G_N, or through the end gate this step."""
        t = self.trajectory
        if result.i_min != t.n:
            return False
        xn, yn, an = t.point(t.n)
        tol = self.config.goal_tolerance_mm
        if math.hypot(inp.x_mm - xn, inp.y_mm - yn) <= tol:
            return True
        if self._prev_xy is None:
            return False
        c, s = math.cos(an), math.sin(an)
        a1 = (inp.x_mm - xn) * c + (inp.y_mm - yn) * s
        a0 = (self._prev_xy[0] - xn) * c + (self._prev_xy[1] - yn) * s
        if not a0 < 0.0 <= a1:
            return False
        u = -a0 / (a1 - a0)  # where the step crosses along = 0
        x = self._prev_xy[0] + u * (inp.x_mm - self._prev_xy[0])
        y = self._prev_xy[1] + u * (inp.y_mm - self._prev_xy[1])
        return abs(-(x - xn) * s + (y - yn) * c) <= tol

    def invalid(self, inp: NavInput) -> NavOutput | None:
        """A "stop" output when the pose is not finite (the search state is left untouched)."""
        if math.isfinite(inp.x_mm) and math.isfinite(inp.y_mm) and math.isfinite(inp.th_rad):
            return None
        nan = math.nan
        return NavOutput(
            v_mm_s=0.0,
            w_deg_s=0.0,
            mode=Mode.DONE if self.done else Mode.STOP,
            stop=None if self.done else Stop(END_MISSED) if self.missed
            else Stop(StopReason.POSE_INVALID),
            eta_min_mm=nan,
            phi_min_deg=nan,
            theta_a_deg=nan,
            i_min=-1 if self.search.p_b is None else self.search.p_b,
            switch_reason=None,
            groups_mm=(nan, nan, nan),
            switches=self.supervisor.switches,
            global_search=None,
        )

    def step(self, inp: NavInput) -> NavOutput:
        """One cycle: state in, command out."""
        bad = self.invalid(inp)
        if bad is not None:
            return bad
        result, groups = self.prepare(inp)
        tx, ax = self.features(result, groups)
        out, fired = self.evaluator.evaluate_row(np.asarray([tx + ax]))
        row = out[0].tolist()
        return self.finish(inp, result, groups, row[:2], row[2:], fired[0].tolist())


def step_many(navigators: Sequence[Navigator], inputs: Sequence[NavInput]) -> list[NavOutput]:
    """One cycle for many robots sharing one configuration: a single batched fuzzy evaluation."""
    if len(navigators) != len(inputs):
        raise ValueError(f"{len(navigators)} navigators but {len(inputs)} inputs")
    if not navigators:
        return []
    evaluator = navigators[0].evaluator
    if any(n.evaluator is not evaluator for n in navigators):
        raise ValueError("step_many needs navigators built from one configuration")
    outputs: list[NavOutput | None] = [
        n.invalid(i) for n, i in zip(navigators, inputs, strict=True)
    ]
    live = [k for k, o in enumerate(outputs) if o is None]
    if live:
        prepared = [navigators[k].prepare(inputs[k]) for k in live]
        feats = [Navigator.features(r, g) for r, g in prepared]
        to, ao, fired = evaluator.evaluate([f[0] for f in feats], [f[1] for f in feats])
        for j, (k, (r, g)) in enumerate(zip(live, prepared, strict=True)):
            outputs[k] = navigators[k].finish(inputs[k], r, g, to[j], ao[j], fired[j])
    return [o for o in outputs if o is not None]
