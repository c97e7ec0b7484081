"""The control cycle, once per SIP: pure state and arithmetic, no I/O and no clock.

The daemon (over real bytes) and the benchmark (in-process, against the emulator's robot model)
both run this one cycle; only where the SIP comes from and where the commands go differ.

`ControlLoop.on_sip` takes a decoded SIP and the time it arrived, and returns what to send and
what to log. It is split in two halves, `observe` and `decide`, so that the benchmark can step
many robots' navigators in one batched evaluation between them:

1. `observe`: unwrap odometry (protocol's `OdometryTracker`, docs/p2os.md §4.3) and map it into
   the world frame (the first SIP of every session is anchored to the current world pose: the
   configured start pose at first, the last estimate after a reconnect, so the pose never
   jumps); keep the latest reading of every sonar with its arrival time (§4.2, §6.3); give the
   navigator its input (pose and front ring);
2. the navigator steps (the paper's supervisor and fuzzy controllers);
3. `decide`: apply the safety stops (`pioneer_bridge.cycle.safety`), clamp to the configured
   limits, and decide whether VEL/RVEL must be (re-)sent: every cycle while moving, so the
   firmware watchdog (§2.3) sees traffic only while this loop is alive; a stop, every cycle
   until the SIP reports both wheels at rest (a stop lost on a noisy link is repeated within
   one cycle, not after ``resend_s``); when standing still, on change and then every
   ``resend_s``. There is no separate PULSE timer anywhere: if this loop
   stalls, the robot's own watchdog stops it.

When SIPs stop coming, `on_quiet` (called by the reader's timer) says once when to stop.
`record` builds the cycle's log record after the commands are out, so logging adds no latency.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import TYPE_CHECKING, Protocol

import numpy as np
import numpy.typing as npt

from pioneer_bridge.config import Limits, Safety, StartPose
from pioneer_bridge.control.trajectory import Trajectory, wrap_angle
from pioneer_bridge.control.types import (
    FRONT_SONARS,
    Mode,
    NavInput,
    NavOutput,
    Stop,
    StopReason,
)
from pioneer_bridge.cycle import safety
from pioneer_bridge.cycle.blocked import BlockedWatch, DetourRules
from pioneer_bridge.cycle.bumpers import BumperRecovery
from pioneer_bridge.cycle.clock import RobotClock
from pioneer_bridge.envelope import Envelope, Verdict, VerdictKind
from pioneer_bridge.logs.record import CycleRecord
from protocol import Command, RobotParams, Sip, encode_command
from protocol.odometry import (
    OdometryPose,
    OdometryTracker,
    sip_rot_vel_deg_s,
    sip_trans_vel_mm_s,
    sonar_range_mm,
)

if TYPE_CHECKING:
    from pioneer_bridge.control.detour import Detour

#: After ENABLE 1 (sent at connect), wait this long for the SIP's motors flag, then send it again,
#: at most ENABLE_ATTEMPTS more times; never after an e-stop (a person resumes: `ctl resume`).
ENABLE_RETRY_S = 0.5
ENABLE_ATTEMPTS = 3
#: Teleop's dead-man: without a drive request for this long the robot stops.
DEADMAN_S = 0.5
#: Backing off before a detour ends early after the envelope stopped it this many cycles.
BACKING_STOPPED_CYCLES = 5
#: The modes in which the robot may move.
MOVING = (Mode.TRACK, Mode.AVOID, Mode.TELEOP, Mode.ESCAPE)
#: Robot time between a SIP leaving the robot and a command sent on it taking effect, beyond the
#: cycle's own processing: the bytes on the wire both ways (a SIP with 8 readings is ~65 bytes,
#: ~70 ms at 9600 baud) and the robot's servo tick. The envelope sweeps the body over it.
LINK_DELAY_S = 0.1
#: Wheel speeds (SIP) above these mean the robot still rolls: a stop is re-sent every cycle
#: until it is at rest. One encoder count of jitter stays below them.
ROLLING_MM_S = 2.0
ROLLING_DEG_S = 1.0
#: On the way to the path's end the forward speed is held to what brakes (at the configured
#: deceleration) within the path left plus this much: the robot arrives slowly and stops
#: within half the 200 mm goal circle, instead of coasting its braking distance past G_N.
ARRIVAL_SLACK_MM = 100.0
#: The stale-SIP stop never comes sooner than this on the host's clock: against an emulator at
#: ten times real time, 300 ms of robot time would be 30 ms, less than a loaded host's
#: scheduling jitter, and the robot would stop and restart on healthy links.
STALE_SIP_HOST_FLOOR_S = 0.1


@dataclass(frozen=True, slots=True)
class BatteryLimits:
    """The robot's battery thresholds (CONFIG packet, docs/p2os.md §5.1), volts."""

    low_v: float | None = None  # warn
    shutdown_v: float | None = None  # stop the robot (latched until `ctl resume`)


@dataclass(frozen=True, slots=True)
class DriveRequest:
    """An operator's teleop command and when it came (the cycle's clock)."""

    v_mm_s: float
    w_deg_s: float
    t_s: float


class Navigating(Protocol):
    """What the cycle steers with: the fuzzy `Navigator`, or a benchmark baseline."""

    def step(self, inp: NavInput) -> NavOutput: ...


@dataclass(frozen=True, slots=True)
class WorldPose:
    """The robot's pose in the world frame (mm, radians)."""

    x_mm: float
    y_mm: float
    th_rad: float


@dataclass(frozen=True, slots=True)
class CycleOutput:
    """One cycle's result: bytes to write now (maybe none), and what `ControlLoop.record` needs
    to build the log record once the bytes are out."""

    commands: bytes
    cmd_vel_mm_s: int
    cmd_rvel_deg_s: int
    pose: WorldPose
    mode: Mode
    stop: Stop | None
    nav: NavOutput | None  # the navigator's output, or None without a path
    verdict: Verdict | None  # the envelope's, for a moving command (None: not consulted)
    sip: Sip
    now_s: float
    cycle: int
    robot_t_s: float
    #: The cycle found the robot blocked and asked for a detour: what it got (None: it did not).
    detour: DetourEvent | None = None
    #: SIPs that a newer one overtook since the previous cycle (`ControlLoop.overtaken`).
    overtaken_sips: int = 0


@dataclass(frozen=True, slots=True)
class DetourEvent:
    """A detour request's outcome: the new reference (None: there is none) and, for people,
    what was planned or why nothing was."""

    text: str
    trajectory: Trajectory | None


#: Plans a detour off the reference in use, for the robot at a world pose, from its closest
#: sample of that reference, around the sonar memory's points (N, 2), passing them far enough
#: for the body to keep the envelope's margin (mm; 0 without an envelope): the new navigator
#: with its detour, or why there is none.
Replanner = Callable[[Trajectory, WorldPose, int, npt.NDArray[np.float64], float],
                     "tuple[Navigating, Detour] | str"]


def clamp(value: float, limit: float) -> float:
    """``value`` limited to ``[-limit, limit]``; NaN becomes 0 (never send garbage)."""
    if math.isnan(value):
        return 0.0
    return max(-limit, min(limit, value))


class ControlLoop:
    """Per-run control state across sessions (reconnects)."""

    def __init__(self, params: RobotParams, *, start: StartPose, limits: Limits,
                 safety_cfg: Safety, navigator: Navigating | None,
                 trajectory_len: int = 0, envelope: Envelope | None = None,
                 reference: Trajectory | None = None, replanner: Replanner | None = None,
                 detour_rules: DetourRules | None = None) -> None:
        """``reference``: the navigator's trajectory; ``replanner``: what plans a detour off
        it when the robot is blocked on its path (`pioneer_bridge.cycle.blocked`; None: the
        robot is never detoured), by ``detour_rules``."""
        self.params = params
        self.limits = limits
        self.safety_cfg = safety_cfg
        self.navigator = navigator
        self.trajectory_len = trajectory_len
        n_sonar = max(len(params.sonar_poses), FRONT_SONARS)
        self._sonar_mm: list[float | None] = [None] * n_sonar
        self._sonar_t_s: list[float | None] = [None] * n_sonar
        self.pose = WorldPose(start.x_mm, start.y_mm, math.radians(start.th_deg))
        self._tracker: OdometryTracker | None = None
        self._anchor: tuple[WorldPose, float, float, float] | None = None
        self._session_start_s = 0.0
        self._last_sip_s: float | None = None
        self._quiet_stop_sent = False
        self._last_sent: tuple[int, int] | None = None
        self._last_sent_s: float | None = None
        self.operator_stop = False
        self.path_done = False
        self.last_mode = Mode.STOP
        self.last_stop: Stop | None = None
        self.last_i_min: int | None = None
        self.cycles = 0
        self.t0_s: float | None = None
        self.battery = BatteryLimits()
        self._battery_stop: str | None = None
        self._estop_seen = False
        self._enable_attempts = 0
        self._enable_sent_s: float | None = None
        self.teleop = False
        self._drive: DriveRequest | None = None
        self.clock = RobotClock()
        self.robot_t_s = 0.0
        self.bumpers = BumperRecovery()
        self.envelope = envelope
        self.reference = reference
        self.replanner = replanner
        self.blocked = BlockedWatch(detour_rules)
        self._backing: tuple[float, float, float] | None = None  # from (x, y) since t
        self._backing_stopped = 0
        #: the cycle's own latency (SIP in to commands out) on the host's clock, as the reader
        #: measures it; the envelope counts it in robot time
        self.host_latency_s = 0.0
        self._overtaken_since_cycle = 0
        self._overtaken_in_cycle = 0  # before the cycle under way

    # -- session boundaries -----------------------------------------------------------------

    def session_started(self, now_s: float) -> None:
        """A new session: fresh odometry tracker (re-anchored), no sonar readings yet."""
        self._tracker = OdometryTracker(self.params)
        self._anchor = None
        self._session_start_s = now_s
        self._last_sip_s = None
        self._quiet_stop_sent = False
        self._last_sent = None
        self._last_sent_s = None
        self._sonar_mm = [None] * len(self._sonar_mm)
        self._sonar_t_s = [None] * len(self._sonar_t_s)
        self._enable_attempts = 0
        self._enable_sent_s = now_s  # the link sent ENABLE 1 at connect
        self._estop_seen = False
        self._drive = None
        self.clock.restart()

    def request_enable(self) -> None:
        """An operator resumes (`ctl resume`): enable the motors again (ENABLE 1 next cycle,
        retried as at connect) and clear a latched battery stop."""
        self._estop_seen = False
        self._enable_attempts = 0
        self._enable_sent_s = None
        self._battery_stop = None
        self.bumpers.reset()

    def note_latency(self, host_s: float) -> None:
        """A cycle's latency (SIP in to commands out, host clock) as the reader measured it;
        the envelope's estimate follows it up at once and down slowly."""
        self.host_latency_s = max(host_s, 0.95 * self.host_latency_s + 0.05 * host_s)

    def set_teleop(self, on: bool) -> None:
        """Drive by operator requests (on) or by the navigator (off); either way through the
        same safety stops."""
        self.teleop = on
        self._drive = None

    def drive(self, v_mm_s: float, w_deg_s: float, now_s: float) -> None:
        """A teleop drive request at ``now_s`` (valid for `DEADMAN_S`)."""
        self._drive = DriveRequest(v_mm_s, w_deg_s, now_s)

    def set_navigator(self, navigator: Navigating | None, trajectory_len: int,
                      reference: Trajectory | None = None) -> None:
        """Follow a new path from the current pose (control socket `path` / `goto`);
        ``reference``: the navigator's trajectory (None: no detour off it)."""
        self.navigator = navigator
        self.trajectory_len = trajectory_len
        self.reference = reference
        self.path_done = False
        self.last_i_min = None
        self.blocked.reset(self.robot_t_s)
        self._backing = None

    # -- the cycle ---------------------------------------------------------------------------

    def on_sip(self, sip: Sip, now_s: float) -> CycleOutput:
        """Run one control cycle on ``sip`` that arrived at ``now_s`` (monotonic seconds)."""
        nav_in = self.observe(sip, now_s)
        nav = None if nav_in is None or self.navigator is None else self.navigator.step(nav_in)
        return self.decide(sip, now_s, nav)

    def observe(self, sip: Sip, now_s: float) -> NavInput | None:
        """First half of a cycle: pose and sonar table from ``sip``; the navigator's input
        (None without a navigator)."""
        if self._tracker is None:
            self.session_started(now_s)
        assert self._tracker is not None
        if self.t0_s is None:
            self.t0_s = now_s
        self._last_sip_s = now_s
        self._quiet_stop_sent = False
        self.cycles += 1
        self._overtaken_in_cycle, self._overtaken_since_cycle = self._overtaken_since_cycle, 0
        self.robot_t_s = self.clock.on_sip(now_s, received=1 + self._overtaken_in_cycle)
        self._take_in(sip, now_s)
        if self.navigator is None or self.teleop:
            return None
        explained = None
        if self.envelope is not None and self.envelope.memory.known is not None:
            explained = [r is not None and r.explained
                         for r in self.envelope.memory.latest[:FRONT_SONARS]]
        return NavInput(x_mm=self.pose.x_mm, y_mm=self.pose.y_mm, th_rad=self.pose.th_rad,
                        sonar_mm=self._sonar_mm[:FRONT_SONARS],
                        v_mm_s=sip_trans_vel_mm_s(sip, self.params),
                        sonar_explained=explained)

    def overtaken(self, sip: Sip, now_s: float) -> None:
        """Take in ``sip``'s odometry and sonar readings without a cycle: a newer SIP overtook
        it while the daemon was behind (`pioneer_bridge.session`). The pose and the sonar
        table and memory take it in, so the next cycle places its own readings from this
        SIP's pose and none is lost. The next cycle gives the robot clock their number: they
        count as received, and the periods they stood for as the host's stall, which
        lengthens the envelope's hold (`RobotClock.host_stall_s`)."""
        if self._tracker is None:
            self.session_started(now_s)
        self._overtaken_since_cycle += 1
        self._take_in(sip, now_s)

    def _take_in(self, sip: Sip, now_s: float) -> None:
        """Pose, sonar table and sonar memory from ``sip``, at the robot clock's time (this
        cycle's in `observe`, the last cycle's for an overtaken SIP)."""
        assert self._tracker is not None
        fired_at = self.pose  # the readings of this SIP fired since the previous one's pose
        self.pose = self._world_pose(self._tracker.update(sip))
        fresh: list[tuple[int, float]] = []
        for reading in sip.sonar:
            if 0 <= reading.index < len(self._sonar_mm):
                # ARIA rounds the converted range (§4.3).
                range_mm = float(round(sonar_range_mm(reading, self.params)))
                self._sonar_mm[reading.index] = range_mm
                self._sonar_t_s[reading.index] = now_s
                fresh.append((reading.index, range_mm))
        if self.envelope is not None:
            # The readings fired during the last SIP period, from poses between the previous
            # SIP's and this one's: the earlier pose puts an obstacle ahead nearer, not farther.
            self.envelope.observe(fresh, fired_at, self.robot_t_s)

    def decide(self, sip: Sip, now_s: float, nav: NavOutput | None) -> CycleOutput:
        """Second half of a cycle: safety stops, limits and the commands to send."""
        if self.teleop:
            nav = self._teleop_output(now_s)
        elif nav is not None:
            self.last_i_min = nav.i_min
            if nav.mode is Mode.DONE:
                self.path_done = True
            elif self._backing is not None:  # blocked: backing off before a detour is planned
                nav = dataclasses.replace(nav, v_mm_s=-self.blocked.rules.back_mm_s,
                                          w_deg_s=0.0, mode=Mode.ESCAPE, stop=None,
                                          to_go_mm=None)
        self._watch_battery(sip)
        bump = self.bumpers.step(sip.front_bumpers, sip.rear_bumpers, self.pose.x_mm,
                                 self.pose.y_mm)
        if bump is not None:
            if bump.for_good:
                nav = NavOutput(0.0, 0.0, Mode.STOP, Stop(StopReason.BUMPERS_GAVE_UP, bump.reason))
            else:
                nav = NavOutput(bump.v_mm_s, 0.0, Mode.ESCAPE if bump.v_mm_s else Mode.STOP,
                                Stop(StopReason.BUMPER, bump.reason))
        stop = safety.check(self._safety_input(sip, now_s, escaping=bump is not None),
                            self.safety_cfg)
        v_meas = sip_trans_vel_mm_s(sip, self.params)
        w_meas = sip_rot_vel_deg_s(sip, self.params)
        verdict: Verdict | None = None
        if stop is not None:
            vel, rvel = 0, 0
            mode = Mode.DONE if stop.reason is StopReason.END_OF_PATH else Mode.STOP
        else:
            assert nav is not None
            v = clamp(nav.v_mm_s, self.limits.max_vel_mm_s)
            w = clamp(nav.w_deg_s, self.limits.max_rvel_deg_s)
            if nav.to_go_mm is not None:
                v = min(v, arrival_speed_mm_s(nav.to_go_mm, self.limits.decel_mm_s2))
            mode = nav.mode if nav.mode in MOVING else Mode.STOP
            stop = nav.stop if mode in (Mode.STOP, Mode.ESCAPE) else None
            if mode is Mode.STOP:
                v = w = 0.0
            elif self.envelope is not None:
                verdict = self._limit(v, w, v_meas, w_meas)
                v, w = verdict.v_mm_s, verdict.w_deg_s
            vel, rvel = round(v), round(w)
        rolling = abs(v_meas) > ROLLING_MM_S or abs(w_meas) > ROLLING_DEG_S
        commands = (self._enable_commands(sip, now_s)
                    + self._commands(vel, rvel, now_s, rolling=rolling))
        self.last_mode = mode
        self.last_stop = stop
        detour = self._watch_blocked(nav, verdict, stop)
        return CycleOutput(
            commands=commands, cmd_vel_mm_s=vel, cmd_rvel_deg_s=rvel, pose=self.pose, mode=mode,
            stop=stop, nav=nav, verdict=verdict, sip=sip, now_s=now_s, cycle=self.cycles,
            robot_t_s=self.robot_t_s, detour=detour, overtaken_sips=self._overtaken_in_cycle)

    def _watch_blocked(self, nav: NavOutput | None, verdict: Verdict | None,
                       stop: Stop | None) -> DetourEvent | None:
        """Back off and ask for a detour when the robot is blocked on its path (`BlockedWatch`);
        a detour found replaces the navigator from the next cycle on."""
        if (self.replanner is None or self.reference is None or nav is None
                or nav.i_min is None or self.teleop or self.path_done):
            return None
        if stop is not None:
            if stop.reason is StopReason.OPERATOR:  # paused on purpose: neither blocked nor backing
                self.blocked.new_path(self.robot_t_s)
                self._backing = None
            return None
        kind = None if verdict is None else verdict.kind
        if self._backing is None:
            if not self.blocked.step(int(nav.i_min), kind, self.robot_t_s):
                return None
            self._backing, self._backing_stopped = (self.pose.x_mm, self.pose.y_mm,
                                                    self.robot_t_s), 0
            return DetourEvent(f"blocked on the path: backing off up to "
                               f"{self.blocked.rules.back_mm:g} mm to plan a detour", None)
        rules = self.blocked.rules
        x0, y0, t0 = self._backing
        if kind is VerdictKind.STOPPED:
            self._backing_stopped += 1
        if (math.hypot(self.pose.x_mm - x0, self.pose.y_mm - y0) < rules.back_mm
                and self._backing_stopped < BACKING_STOPPED_CYCLES
                and self.robot_t_s - t0 < rules.back_max_s):
            return None
        self._backing = None
        points = (self.envelope.memory.points.copy() if self.envelope is not None
                  else np.zeros((0, 2)))
        keep_mm = self.envelope.config.margin_mm if self.envelope is not None else 0.0
        found = self.replanner(self.reference, self.pose, int(nav.i_min), points, keep_mm)
        self.blocked.new_path(self.robot_t_s)
        if isinstance(found, str):
            return DetourEvent(f"blocked on the path, no detour: {found}", None)
        navigator, detour = found
        self.navigator = navigator
        self.reference = detour.trajectory
        self.trajectory_len = detour.trajectory.n + 1
        self.last_i_min = None
        return DetourEvent(f"blocked on the path: {detour.describe()}", detour.trajectory)

    @property
    def sip_stale_host_s(self) -> float:
        """``sip_stale_s`` of robot time in host seconds, but at least `STALE_SIP_HOST_FLOOR_S`
        (or ``sip_stale_s`` if shorter): how long the reader may wait for a SIP before
        `on_quiet` stops the robot (shorter against an emulator faster than real time)."""
        stale = self.safety_cfg.sip_stale_s
        return max(stale / max(1.0, self.clock.rate), min(stale, STALE_SIP_HOST_FLOOR_S))

    @property
    def quiet_deadline_s(self) -> float:
        """The time (``now_s``'s clock) after which `on_quiet` stops the robot if no SIP has
        come: the last SIP's, or the session's start, plus `sip_stale_host_s`."""
        last_s = self._session_start_s if self._last_sip_s is None else self._last_sip_s
        return last_s + self.sip_stale_host_s

    def on_quiet(self, now_s: float) -> tuple[Stop, bytes] | None:
        """No SIP lately: the stop and its VEL 0 / RVEL 0 bytes, once per quiet spell, as soon
        as the last SIP is older than ``sip_stale_s`` of robot time (the robot's own watchdog
        would stop it only after about 2 s, §2.3); None otherwise."""
        if self._quiet_stop_sent or now_s <= self.quiet_deadline_s:
            return None
        stop = safety.check(safety.SafetyInput(now_s=now_s, link_up=True,
                                               last_sip_s=self._last_sip_s,
                                               session_start_s=self._session_start_s,
                                               time_rate=self.clock.rate),
                            self.safety_cfg)
        if stop is None or stop.reason is not StopReason.SIP_STALE:
            return None
        self._quiet_stop_sent = True
        self.last_mode, self.last_stop = Mode.STOP, stop
        return stop, self.stop_commands(now_s)

    def stop_commands(self, now_s: float) -> bytes:
        """VEL 0 and RVEL 0 for a stop outside the cycle (stale SIPs, operator, shutdown),
        counted as sent at ``now_s``."""
        self._last_sent = (0, 0)
        self._last_sent_s = now_s
        return encode_command(Command.VEL, 0) + encode_command(Command.RVEL, 0)

    @property
    def front_sonar_mm(self) -> list[float | None]:
        """Latest range per front sonar (mm), None before the first reading."""
        return self._sonar_mm[:FRONT_SONARS]

    def progress(self) -> float | None:
        """Fraction of the reference passed (closest-point index over its length)."""
        if self.path_done:
            return 1.0
        if self.last_i_min is None or self.trajectory_len <= 1:
            return None
        return min(1.0, self.last_i_min / (self.trajectory_len - 1))

    def record(self, out: CycleOutput, cycle_latency_ms: float | None = None) -> CycleRecord:
        """The `/pioneer/cycle` record of the cycle that produced ``out`` (call it before the
        next SIP: the sonar table is read as it is now)."""
        sip, nav = out.sip, out.nav
        assert self.t0_s is not None
        return CycleRecord(
            t_s=out.now_s - self.t0_s,
            cycle=out.cycle,
            robot_t_s=out.robot_t_s,
            x_mm=out.pose.x_mm,
            y_mm=out.pose.y_mm,
            th_deg=math.degrees(out.pose.th_rad),
            v_mm_s=sip_trans_vel_mm_s(sip, self.params),
            w_deg_s=sip_rot_vel_deg_s(sip, self.params),
            sonar_mm=tuple(self._sonar_mm),
            sonar_age_ms=tuple(None if t is None else (out.now_s - t) * 1000.0
                               for t in self._sonar_t_s),
            mode=out.mode,
            stop_reason=None if out.stop is None else str(out.stop),
            switch_reason=None if nav is None else nav.switch_reason,
            eta_min_mm=None if nav is None else _finite(nav.eta_min_mm),
            phi_min_deg=None if nav is None else _finite(nav.phi_min_deg),
            theta_a_deg=None if nav is None else _finite(nav.theta_a_deg),
            i_min=None if nav is None or nav.i_min is None else int(nav.i_min),
            nav_vel_mm_s=None if nav is None else _finite(nav.v_mm_s),
            nav_rvel_deg_s=None if nav is None else _finite(nav.w_deg_s),
            limiter=None if out.verdict is None else out.verdict.kind.value,
            limiter_reason=None if out.verdict is None else out.verdict.reason,
            clearance_mm=None if out.verdict is None else _finite(out.verdict.clearance_mm),
            memory_points=None if self.envelope is None else len(self.envelope.memory),
            cmd_vel_mm_s=out.cmd_vel_mm_s,
            cmd_rvel_deg_s=out.cmd_rvel_deg_s,
            motors_enabled=sip.motors_enabled,
            estop=sip.estop,
            stall=sip.left_stalled or sip.right_stalled,
            battery_v=battery_v(sip),
            state_of_charge_pct=None if sip.state_of_charge_pct is None
            else float(sip.state_of_charge_pct),
            cycle_latency_ms=cycle_latency_ms,
            overtaken_sips=out.overtaken_sips,
            detour=None if out.detour is None else out.detour.text,
        )

    # -- internals ---------------------------------------------------------------------------

    def _world_pose(self, odo: OdometryPose) -> WorldPose:
        if self._anchor is None:
            self._anchor = (self.pose, float(odo.x_mm), float(odo.y_mm), float(odo.th_rad))
        world0, ox, oy, oth = self._anchor
        dth = world0.th_rad - oth
        dx, dy = float(odo.x_mm) - ox, float(odo.y_mm) - oy
        cos_t, sin_t = math.cos(dth), math.sin(dth)
        return WorldPose(
            x_mm=world0.x_mm + cos_t * dx - sin_t * dy,
            y_mm=world0.y_mm + sin_t * dx + cos_t * dy,
            th_rad=wrap_angle(world0.th_rad + float(odo.th_rad) - oth),
        )

    def _safety_input(self, sip: Sip, now_s: float, *,
                      escaping: bool = False) -> safety.SafetyInput:
        # Backing away from a bumper hit, the wheels may stall against the obstacle: that is
        # what the escape is for, so the stall stop waits for it to end.
        return safety.SafetyInput(
            now_s=now_s, link_up=True, last_sip_s=self._last_sip_s, estop=sip.estop,
            stall_left=sip.left_stalled and not escaping,
            stall_right=sip.right_stalled and not escaping,
            sonar_age_s=[None if t is None else now_s - t
                         for t in self._sonar_t_s[:FRONT_SONARS]],
            session_start_s=self._session_start_s, operator_stop=self.operator_stop,
            path_done=self.path_done and not self.teleop,
            has_path=self.navigator is not None or self.teleop,
            motors_enabled=sip.motors_enabled, motors_detail=self._motors_detail(),
            battery_detail=self._battery_stop, time_rate=self.clock.rate)

    def _limit(self, v: float, w: float, v_meas: float, w_meas: float) -> Verdict:
        """The envelope's last word on (v, w): the body swept over the data's age, the latency
        until the command acts, the time it stays in force and the braking after it, all in
        robot time."""
        assert self.envelope is not None
        latency_s = self.host_latency_s * self.clock.rate + LINK_DELAY_S
        age_s = self.clock.period_s / 2.0
        in_flight = None
        if self._last_sent is not None:
            in_flight = converging_speeds(v_meas, w_meas, self._last_sent, self.limits,
                                          age_s + latency_s)
        # Until the next SIP that arrives, but the stale-SIP stop ends it in any case. That
        # stop waits ``sip_stale_s``, or `sip_stale_host_s` of host time when that is more
        # robot time: against a fast emulator (at 10x its 100 ms floor is 1 s of the robot's).
        stop_wait_s = max(self.safety_cfg.sip_stale_s, self.sip_stale_host_s * self.clock.rate)
        # A host that keeps the daemon from its cycles keeps that stop from firing too: the
        # longest it has lately done so comes on top (`RobotClock.host_stall_s`).
        hold_s = min(self.clock.sip_wait_s(), stop_wait_s) + self.clock.host_stall_s
        return self.envelope.limit(v, w, pose=self.pose, v_meas_mm_s=v_meas,
                                   w_meas_deg_s=w_meas, age_s=age_s, latency_s=latency_s,
                                   in_flight=in_flight, hold_s=hold_s)

    def _teleop_output(self, now_s: float) -> NavOutput:
        drive = self._drive
        if drive is None or now_s - drive.t_s > DEADMAN_S:
            detail = ("waiting for the first" if drive is None
                      else f"none for {now_s - drive.t_s:.1f} s (dead-man {DEADMAN_S:g} s)")
            return NavOutput(0.0, 0.0, Mode.STOP, Stop(StopReason.TELEOP_IDLE, detail))
        return NavOutput(drive.v_mm_s, drive.w_deg_s, Mode.TELEOP)

    def _watch_battery(self, sip: Sip) -> None:
        """Latch the battery stop at the shutdown voltage (the voltage sags under load and
        recovers at rest: only an operator's resume clears it)."""
        volts = battery_v(sip)
        limit = self.battery.shutdown_v
        if self._battery_stop is None and limit is not None and volts is not None \
                and 0.0 < volts <= limit:
            self._battery_stop = (f"{volts:.1f} V at or below the shutdown voltage {limit:.1f} V:"
                                  " charge the battery, then `pioneer-bridge ctl resume`")

    def _motors_detail(self) -> str:
        if self._estop_seen:
            return "off after the e-stop: release it, then `pioneer-bridge ctl resume`"
        if self._enable_attempts >= ENABLE_ATTEMPTS:
            return (f"still off after {self._enable_attempts + 1} ENABLE 1: release the e-stop"
                    " or press the motors button, then `pioneer-bridge ctl resume`")
        return "waiting for the motors flag after ENABLE 1"

    def _enable_commands(self, sip: Sip, now_s: float) -> bytes:
        """ENABLE 1 again while the motors stay off (bounded, never after an e-stop)."""
        if sip.estop:
            self._estop_seen = True
        if sip.motors_enabled or sip.estop or self._estop_seen:
            return b""
        if self._enable_sent_s is not None and (
                now_s - self._enable_sent_s < ENABLE_RETRY_S
                or self._enable_attempts >= ENABLE_ATTEMPTS):
            return b""
        if self._enable_sent_s is not None:
            self._enable_attempts += 1
        self._enable_sent_s = now_s
        return encode_command(Command.ENABLE, 1)

    def _commands(self, vel: int, rvel: int, now_s: float, *, rolling: bool) -> bytes:
        """VEL and RVEL when due: on change, every cycle while commanded to move or while the
        robot still rolls (``rolling``: the SIP's wheel speeds), else every ``resend_s``."""
        moving = (vel, rvel) != (0, 0) or rolling
        due = (self._last_sent != (vel, rvel) or moving or self._last_sent_s is None
               or now_s - self._last_sent_s >= self.safety_cfg.resend_s)
        if not due:
            return b""
        self._last_sent = (vel, rvel)
        self._last_sent_s = now_s
        return encode_command(Command.VEL, vel) + encode_command(Command.RVEL, rvel)


def converging_speeds(v_meas_mm_s: float, w_meas_deg_s: float, last_sent: tuple[int, int],
                      limits: Limits, react_s: float) -> tuple[float, float]:
    """The (v, w) the robot may reach within ``react_s``: the measured speeds moved toward the
    last command sent, at most at the configured accelerations (the robot keeps converging on
    that command until the next one acts)."""
    def toward(value: float, target: float, step: float) -> float:
        return value + max(-step, min(step, target - value))

    return (toward(v_meas_mm_s, last_sent[0], limits.accel_mm_s2 * react_s),
            toward(w_meas_deg_s, last_sent[1], limits.rot_accel_deg_s2 * react_s))


def arrival_speed_mm_s(to_go_mm: float, decel_mm_s2: float) -> float:
    """The forward speed from which braking at ``decel_mm_s2`` stops within ``to_go_mm`` of
    path plus `ARRIVAL_SLACK_MM`."""
    return math.sqrt(2.0 * decel_mm_s2 * (max(to_go_mm, 0.0) + ARRIVAL_SLACK_MM))


def battery_v(sip: Sip) -> float | None:
    """The SIP's battery voltage: the finer BATTERYX10 field where the robot sends it, else
    BATTERY (both decivolts, docs/p2os.md §4.2); None when neither is set."""
    dv = sip.battery_x10_dv if sip.battery_x10_dv else sip.battery_dv
    return dv / 10.0 if dv else None


def _finite(value: float | None) -> float | None:
    if value is None:
        return None
    f = float(value)
    return f if math.isfinite(f) else None
