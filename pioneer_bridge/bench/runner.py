"""The in-process runner: the daemon's control cycle against the emulator's robot model.

Nothing here re-implements the daemon. Each robot is a `sim.robot.SimRobot` (the model the byte
server steps) and a `pioneer_bridge.cycle.loop.ControlLoop` (the cycle the daemon runs) with the
daemon's default limits and safety settings; between them, a `LinkModel` stands for the bytes:

1. every 100 ms of robot time the robot's SIP is built by `sim.sip.build_sip`, as the byte
   server builds it, carrying the sonar readings fired since the previous SIP (some lost with
   ``sonar_loss``); the whole SIP is lost with ``sip_loss``;
2. the cycle runs on it (`observe`, the navigator, `decide`), at the robot time the command takes
   effect: the SIP's tick plus a command latency drawn from the link model. The commands it
   emits take effect then (on the emulator's 10 ms physics grid), so the robot keeps driving on
   the previous command for that long, as it does over a real link;
3. when SIPs are lost, the cycle's quiet timer (`ControlLoop.on_quiet`) stops the robot as the
   daemon's reader does: at the moment the last SIP is `ControlLoop.sip_stale_host_s` old
   (`ControlLoop.quiet_deadline_s`), between ticks if that is where it falls;
4. the run ends by the same rules as a scripted daemon run (`pioneer_bridge.cycle.ending`),
   with a time limit added.

At connect the robot gets the daemon's SETV/SETRV/SETA/SETRA and ENABLE 1
(`pioneer_bridge.link.movement_commands`). The trace for the metrics is the emulator's *true*
pose at each SIP tick (what an outside check would use); the cycle records carry the cycle's
view, exactly as the daemon logs them.

Many robots advance in lockstep (`run_batch`) so that fuzzy navigators of one configuration
share one batched fuzzy evaluation per cycle (`step_many`), which gives the same numbers as
stepping each alone.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from pioneer_bridge.bench.linkmodel import LinkModel
from pioneer_bridge.bench.metrics import RunTrace
from pioneer_bridge.config import Limits, Safety, StartPose
from pioneer_bridge.control.trajectory import Trajectory
from pioneer_bridge.control.types import NavInput, NavOutput
from pioneer_bridge.cycle.blocked import DetourRules
from pioneer_bridge.cycle.ending import EndingRules, RunEnding
from pioneer_bridge.cycle.loop import ControlLoop, CycleOutput, Navigating, Replanner
from pioneer_bridge.envelope import Envelope, EnvelopeConfig
from pioneer_bridge.logs.record import CycleRecord
from protocol import Command, Sip, SonarReading, robot_params
from protocol.packets import encode_packet_body
from sim.robot import SimRobot
from sim.sip import build_sip, raw_readings
from sim.world import World

CYCLE_S = 0.1  # the SIP period (docs/p2os.md §4.2)
STEP_S = 0.01  # the emulator's physics grid (sim.server.ServerConfig.step_s)
FRAME_OVERHEAD = 5  # header 2, byte count 1, checksum 2 (docs/p2os.md §1)


@dataclass(frozen=True, slots=True)
class RunOptions:
    """Limits and link of one in-process run."""

    time_limit_s: float | None = None  # None: time_limit_for(reference)
    ending: EndingRules = EndingRules()
    link: LinkModel = LinkModel()
    limits: Limits = Limits()  # the daemon's defaults
    safety: Safety = Safety()
    envelope: EnvelopeConfig = EnvelopeConfig()  # the daemon's default: on
    detour: DetourRules = DetourRules()  # the daemon's default: on
    seed: int = 0
    record_cycles: bool = True
    keep_sips: bool = False  # keep every SIP the cycle saw, its time and latency (for a replay)


@dataclass(slots=True)
class RunOutcome:
    """What a run produced: the true-pose trace, cycle records for the log, how it ended."""

    trace: RunTrace
    time_limit_s: float
    end_reason: str
    sim_contacts: int
    records: list[CycleRecord] = field(default_factory=list)
    #: the detours taken: (the cycle's ``t_s`` in its record, the new reference), in order;
    #: the cycles after that one follow it
    detours: list[tuple[float, Trajectory]] = field(default_factory=list)


def reference_array(trajectory: Trajectory) -> np.ndarray:
    """The reference as an (N, 3) array of x_mm, y_mm, alpha_rad."""
    return np.column_stack((trajectory.x_mm, trajectory.y_mm, trajectory.alpha_rad))


def time_limit_for(
    reference: np.ndarray, cruise_mm_s: float = 150.0, slack_s: float = 60.0
) -> float:
    """A generous limit: the path at half the fuzzy controllers' top speed, plus a minute."""
    length = float(np.hypot(np.diff(reference[:, 0]), np.diff(reference[:, 1])).sum())
    return length / cruise_mm_s + slack_s


def _grid(t_s: float) -> float:
    """The physics step at or before ``t_s``: where the emulator applies a command."""
    return math.floor(t_s / STEP_S + 1e-9) * STEP_S


class Episode:
    """One robot's run, advanced a cycle at a time so that many can share a batched step."""

    def __init__(
        self,
        world: World,
        navigator: Navigating,
        trajectory: Trajectory,
        options: RunOptions | None = None,
        replanner: Replanner | None = None,
    ) -> None:
        """``replanner``: the cycle's detour planner (`ControlLoop`; None: no detours)."""
        from pioneer_bridge.link import movement_commands

        self.opts = opts = options or RunOptions()
        self.world, self.trajectory = world, trajectory
        self.limit_s = (
            opts.time_limit_s
            if opts.time_limit_s is not None
            else time_limit_for(reference_array(trajectory))
        )
        # As pioneer-sim by default: every sonar the robot model's parameters declare.
        self.robot = robot = SimRobot(world, seed=opts.seed)
        for command, arg in movement_commands(opts.limits, None):
            _apply(robot, command, arg)
        robot.enable_motors(True)
        start = world.robot
        params = robot_params(start.model)
        self.loop = ControlLoop(
            params,
            start=StartPose(start.x_mm, start.y_mm, start.th_deg),
            limits=opts.limits,
            safety_cfg=opts.safety,
            navigator=navigator,
            trajectory_len=trajectory.n + 1,
            envelope=Envelope(params, opts.envelope, world.known_shapes()),
            reference=trajectory,
            replanner=replanner,
            detour_rules=opts.detour,
        )
        self.loop.session_started(0.0)
        self.ending = RunEnding(dataclasses.replace(opts.ending, time_limit_s=self.limit_s))
        self._rng = np.random.default_rng(opts.seed + 7919)  # the link's own stream
        self._pending: list[SonarReading] = []
        self._commands: list[tuple[float, int, int]] = []  # (time, vel, rvel), in order
        self._ts: list[float] = []
        self._xs: list[float] = []
        self._ys: list[float] = []
        self._ths: list[float] = []
        self._vs: list[float] = []
        self._modes: list[str] = []
        self.records: list[CycleRecord] = []
        self.detours: list[tuple[float, Trajectory]] = []
        self.sips: list[tuple[Sip, float, float]] = []  # SIP, arrival, latency noted after it
        self.k = 0
        self.finished = False
        self.end_reason = "time limit"
        self._sip: Sip | None = None
        self._now_s = 0.0

    @property
    def navigator(self) -> Navigating:
        """The navigator the cycle follows now (a detour replaces the first one)."""
        navigator = self.loop.navigator
        assert navigator is not None
        return navigator

    @property
    def t_s(self) -> float:
        """Robot time of the current SIP tick."""
        return self.k * CYCLE_S

    def observe(self) -> NavInput | None:
        """The tick: the robot's SIP (or none, if the link loses it); the cycle's first half."""
        robot, link, t = self.robot, self.opts.link, self.t_s
        fired = raw_readings(robot, robot.readings())
        if link.sonar_loss > 0.0:
            fired = [r for r in fired if self._rng.random() >= link.sonar_loss]
        self._pending.extend(fired)
        truth = robot.pose
        self._ts.append(t)
        self._xs.append(truth.x_mm)
        self._ys.append(truth.y_mm)
        self._ths.append(truth.th_rad)
        self._vs.append(robot.drive.v_mm_s)
        self._now_s = t + link.draw_latency_s(self._rng)
        sip = build_sip(robot, self._pending)
        self._pending = []  # sent: if the SIP is lost, its readings are lost with it
        if (link.sip_loss > 0.0 or link.corrupt > 0.0) and link.sip_lost(
                self._rng, FRAME_OVERHEAD + len(encode_packet_body(sip))):
            self._sip = None
            return None
        self._sip = sip
        self._stop_if_quiet(before_s=self._now_s)  # the stop the reader sent while it waited
        if self.opts.keep_sips:
            self.sips.append((self._sip, self._now_s, self._now_s - t))
        return self.loop.observe(self._sip, self._now_s)

    def decide(self, nav: NavOutput | None) -> None:
        """The cycle's second half, its record and end rules; then the robot runs to the next
        tick, taking the commands when they arrive."""
        t_next = self.t_s + CYCLE_S
        if self._sip is not None:
            out = self.loop.decide(self._sip, self._now_s, nav)
            # What the daemon's reader measures and tells the loop, here the link's latency.
            self.loop.note_latency(self._now_s - self.t_s)
            if out.commands:
                self._commands.append((self._now_s, out.cmd_vel_mm_s, out.cmd_rvel_deg_s))
            self._after_cycle(out)
        else:
            self._stop_if_quiet(before_s=t_next)
            if self.t_s >= self.limit_s - 1e-9:
                self.finished, self.end_reason = True, f"time limit ({self.limit_s:g} s)"
        self._modes.append(self.loop.last_mode.value)
        self.k += 1
        if self.finished:
            return
        self._run_until(t_next)

    def _stop_if_quiet(self, before_s: float) -> None:
        """The daemon's reader waits for a SIP with a timeout and stops the robot when it
        expires (`pioneer_bridge.session`): if that moment comes before ``before_s``, the stop
        goes out then, not at the next tick."""
        at_s = self.loop.quiet_deadline_s + 1e-9
        if at_s < before_s and self.loop.on_quiet(at_s) is not None:
            self._commands.append((at_s, 0, 0))

    def _after_cycle(self, out: CycleOutput) -> None:
        record = self.loop.record(out)
        if self.opts.record_cycles:
            self.records.append(record)
        end = self.ending.update(out, self.t_s, record.w_deg_s)
        if out.detour is not None and out.detour.trajectory is not None:
            self.detours.append((record.t_s, out.detour.trajectory))
            if end is None:  # a new reference from the next cycle on (this one's is the old)
                self.ending.reset_progress(self.t_s)
        if end is not None:
            self.finished = True
            self.end_reason = "done" if end.done else end.reason

    def _run_until(self, t_next: float) -> None:
        robot = self.robot
        while self._commands and _grid(self._commands[0][0]) < t_next - 1e-9:
            t_cmd, vel, rvel = self._commands.pop(0)
            t_apply = max(_grid(t_cmd), robot.t_s)
            if t_apply > robot.t_s:
                robot.step(t_apply - robot.t_s)
            robot.set_vel(vel)
            robot.set_rvel(rvel)
        if t_next > robot.t_s:
            robot.step(t_next - robot.t_s)

    def outcome(self) -> RunOutcome:
        """The finished run."""
        trace = RunTrace(
            np.asarray(self._ts),
            np.asarray(self._xs),
            np.asarray(self._ys),
            np.asarray(self._ths),
            np.asarray(self._vs),
            tuple(self._modes),
        )
        return RunOutcome(
            trace, self.limit_s, self.end_reason, self.robot.contact_count, self.records,
            self.detours,
        )


def _apply(robot: SimRobot, command: Command, arg: int) -> None:
    """The connect-time settings, as the byte server applies them (docs/p2os.md §3)."""
    if command is Command.SETV:
        robot.set_max_vel(float(arg))
    elif command is Command.SETRV:
        robot.set_max_rvel(float(arg))
    elif command is Command.SETA:
        robot.set_accel(float(arg))
    elif command is Command.SETRA:
        robot.set_rot_accel(float(arg))
    else:
        raise ValueError(f"no connect-time setting {command.name}")


def step_navigators(
    navigators: Sequence[Navigating], inputs: Sequence[NavInput]
) -> list[NavOutput]:
    """One cycle's navigator step for many robots: fuzzy navigators of one configuration
    share one batched evaluation (`step_many`); any other steps alone."""
    from pioneer_bridge.control.navigator import Navigator, step_many

    out: list[NavOutput | None] = [None] * len(navigators)
    groups: dict[int, list[int]] = {}
    for i, nav in enumerate(navigators):
        if isinstance(nav, Navigator):
            groups.setdefault(id(nav.evaluator), []).append(i)
        else:
            out[i] = nav.step(inputs[i])
    for idx in groups.values():
        batch = [navigators[i] for i in idx]
        results = step_many([n for n in batch if isinstance(n, Navigator)],
                            [inputs[i] for i in idx])
        for i, res in zip(idx, results, strict=True):
            out[i] = res
    return [o for o in out if o is not None]


def step_each(navigators: Sequence[Navigating], inputs: Sequence[NavInput]) -> list[NavOutput]:
    """The unbatched step: each navigator on its own (what the daemon does)."""
    return [n.step(i) for n, i in zip(navigators, inputs, strict=True)]


def run_batch(episodes: Sequence[Episode], batched: bool = True) -> list[RunOutcome]:
    """Advance every episode in lockstep until all have ended."""
    step = step_navigators if batched else step_each
    active = list(episodes)
    while active:
        inputs = [e.observe() for e in active]
        live = [k for k, inp in enumerate(inputs) if inp is not None]
        navs: list[NavOutput | None] = [None] * len(active)
        outs = step([active[k].navigator for k in live],
                    [inp for inp in inputs if inp is not None])
        for k, out in zip(live, outs, strict=True):
            navs[k] = out
        for e, nav in zip(active, navs, strict=True):
            e.decide(nav)
        active = [e for e in active if not e.finished]
    return [e.outcome() for e in episodes]

