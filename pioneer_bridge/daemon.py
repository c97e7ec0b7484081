"""The daemon's life: start-up checks, the reconnect loop, signals, the control socket, the log.

`main_from_args` is `pioneer-bridge run`: it loads the configuration and the path (any problem:
a message naming the file and key, exit 2, nothing started), then runs `Daemon` under asyncio:

- connect (`pioneer_bridge.link`), run a `Session` until it fails, reconnect with backoff;
- one MCAP log per run through `RunLog` (opened at the first connect, when the robot model
  is known), after recovering unfinished logs of the log directory;
- systemd: READY=1 after the first SIP, WATCHDOG=1 only from healthy control cycles, STOPPING=1
  on shutdown (`sdnotify`);
- SIGINT/SIGTERM: VEL 0, RVEL 0, ENABLE 0, SONAR 0, CLOSE, finish the log, exit 0.

Exit codes: 0 (signal, or --until-done and the path completed), 1 (--until-done and the run ended
otherwise: link lost for good, e-stop, no path), 2 (bad configuration, world or path).
"""

from __future__ import annotations

import argparse
import asyncio
import contextlib
import dataclasses
import gc
import math
import signal
import sys
import time
from collections.abc import Callable
from datetime import UTC, datetime
from pathlib import Path
from typing import Any, TextIO

import structlog

from pioneer_bridge.backoff import Backoff, BackoffPolicy
from pioneer_bridge.config import DaemonConfig, apply_overrides, load_config
from pioneer_bridge.ctlsocket import ControlServer, RequestError
from pioneer_bridge.cycle.ending import RunEnd
from pioneer_bridge.cycle.loop import ControlLoop, CycleOutput
from pioneer_bridge.errors import ConfigError, PlanError
from pioneer_bridge.latency import LatencyStats
from pioneer_bridge.link import ConnectOptions, Link, connect
from pioneer_bridge.listeners import (
    BatteryReporter,
    CycleListener,
    ModeReporter,
    ProgressReporter,
    SystemdReporter,
    UntilDone,
)
from pioneer_bridge.live import LiveSettings
from pioneer_bridge.logs.record import CycleRecord
from pioneer_bridge.plan import (
    RunPlan,
    build_plan,
    check_goal,
    load_path_file,
    plan_goto,
)
from pioneer_bridge.session import Session, SessionEnd
from pioneer_bridge.status import PoseStatus, Status

log = structlog.get_logger("pioneer_bridge")

ProgressSink = Callable[[Status], None]
#: With --until-done and no [link] max_reconnects, give up after this many failures in a row.
UNTIL_DONE_MAX_RECONNECTS = 10
#: `ctl goto` plans in a worker thread for at most this long (the robot keeps its current
#: behaviour meanwhile); a longer search is refused.
GOTO_PLAN_TIMEOUT_S = 10.0


def configure_logging(stream: TextIO | None = None) -> None:
    """structlog: JSON lines when not on a terminal (journald), readable console on one."""
    out = stream if stream is not None else sys.stderr
    renderer: Any = (structlog.dev.ConsoleRenderer(colors=False) if out.isatty()
                     else structlog.processors.JSONRenderer())
    structlog.configure(
        processors=[structlog.processors.add_log_level,
                    structlog.processors.TimeStamper(fmt="iso", utc=True),
                    renderer],
        logger_factory=structlog.PrintLoggerFactory(file=out),
        cache_logger_on_first_use=False,
    )


async def _cancel(task: asyncio.Task[Any]) -> None:
    """Cancel ``task`` and wait for it, cancelling again every 100 ms while it runs: a library
    call that swallows one cancellation (Python 3.11's wait_for, when its awaitable completes
    in the same step) must not keep a stopping daemon alive."""
    while not task.done():
        task.cancel()
        await asyncio.wait({task}, timeout=0.1)
    with contextlib.suppress(asyncio.CancelledError):
        task.result()


class Daemon:
    """One run of the daemon against one robot link."""

    def __init__(self, cfg: DaemonConfig, plan: RunPlan, *, until_done: bool = False,
                 notifier: Any = None, on_progress: ProgressSink | None = None,
                 progress_every_s: float = 1.0, connect_options: ConnectOptions | None = None,
                 log_prefix: str = "pioneer", live: LiveSettings | None = None) -> None:
        self.cfg = cfg
        self.plan = plan
        self.until_done = until_done
        self.notifier = notifier
        self.on_progress = on_progress
        self.progress_every_s = progress_every_s
        self.connect_options = connect_options or ConnectOptions(
            open_timeout_s=cfg.link.connect_timeout_s)
        self.log_prefix = log_prefix  # "pioneer" or "demo": the names recovery knows
        self.live = live  # serve the run live over Foxglove's WebSocket protocol (--live)
        self.latency = LatencyStats()
        self.link_state = "starting"
        self.link: Link | None = None
        self.session: Session | None = None
        self.loop: ControlLoop | None = None
        self.runlog: Any = None
        self.sessions = 0
        self.link_losses = 0
        self.exit_reason: str | None = None
        self.last_record: CycleRecord | None = None
        self.planning: asyncio.Task[None] | None = None  # a `ctl goto` being planned
        self.plan_state: str | None = None  # "planning ...", "failed: ...", None
        self._shutdown = asyncio.Event()
        self._model: str | None = plan.model
        self._modes = ModeReporter()
        self._until_done = UntilDone(self._run_ended) if until_done else None
        self._listeners: list[CycleListener] = []

    # -- life cycle -------------------------------------------------------------------------

    def request_shutdown(self) -> None:
        """Ask the daemon to stop the robot and exit (signal handlers call this)."""
        self._shutdown.set()

    async def run(self) -> int:
        """Run until a signal (0) or, with until_done, the end of the run (0 done / 1 not)."""
        aloop = asyncio.get_running_loop()
        for sig in (signal.SIGINT, signal.SIGTERM):
            with contextlib.suppress(NotImplementedError, RuntimeError):
                aloop.add_signal_handler(sig, self.request_shutdown)
        self._listeners = self._make_listeners()
        self._recover_logs()
        server: ControlServer | None = None
        code = 1
        try:
            if self.cfg.socket is not None:
                server = ControlServer(self.cfg.socket, self)
                try:
                    await server.start()
                except OSError as exc:
                    log.error("control socket", error=str(exc))
                    self.exit_reason = f"control socket: {exc}"
                    return 2
                log.info("control socket", path=str(self.cfg.socket))
            main = asyncio.create_task(self._link_loop(), name="pioneer-link")
            stop = asyncio.create_task(self._shutdown.wait(), name="pioneer-shutdown")
            done, _ = await asyncio.wait({main, stop}, return_when=asyncio.FIRST_COMPLETED)
            if main in done:
                stop.cancel()
                code = main.result()
            else:
                log.info("shutdown requested")
                self.exit_reason = "signal"
                await _cancel(main)
                code = 0
        finally:
            self.link_state = "stopping"
            if self.notifier is not None:
                self.notifier.stopping("stopping the robot")
            if self.planning is not None:
                self.planning.cancel()
            await self._close_link(polite=True)
            if server is not None:
                await server.close()
            self._log_latency()
            self._close_log()
            self.link_state = "stopped"
            for sig in (signal.SIGINT, signal.SIGTERM):
                with contextlib.suppress(NotImplementedError, RuntimeError, ValueError):
                    aloop.remove_signal_handler(sig)
        log.info("exit", code=code, reason=self.exit_reason)
        return code

    async def _link_loop(self) -> int:
        link_cfg = self.cfg.link
        attempts = link_cfg.max_reconnects
        if attempts is None and self.until_done:
            attempts = UNTIL_DONE_MAX_RECONNECTS  # a scripted run must end by itself
        backoff = Backoff(BackoffPolicy(initial_s=link_cfg.backoff_initial_s,
                                        max_s=link_cfg.backoff_max_s, jitter=0.1,
                                        max_attempts=attempts))
        if self.until_done and self.plan.trajectory is None:
            self.exit_reason = "no path to follow"
            log.error("no path", hint="give --world, --path or a [path] in the configuration")
            return 1
        while True:
            self.link_state = "connecting"
            try:
                link = await connect(link_cfg.url, self.cfg.limits, self.connect_options)
            except (ConnectionError, OSError) as exc:
                log.warning("connect failed", url=str(link_cfg.url), error=str(exc))
                if not await self._wait_backoff(backoff):
                    return 1
                continue
            self.link = link
            self.sessions += 1
            started_s = time.monotonic()
            try:
                self._connected(link)
            except PlanError as exc:  # the robot's model does not fit the plan
                self.exit_reason = str(exc)
                log.error("robot does not fit the plan", error=str(exc))
                return 2
            assert self.loop is not None
            session = Session(link, self.loop, link_lost_s=link_cfg.link_lost_s,
                              latency=self.latency, on_cycle=self._on_cycle, on_event=self._event,
                              end_when_done=self.until_done)
            self.session = session
            try:
                end = await session.run()
            except Exception as exc:  # a bug in a cycle: stop the robot, resync, keep serving
                log.exception("control cycle failed", error=f"{type(exc).__name__}: {exc}")
                with contextlib.suppress(Exception):
                    link.send(self.loop.stop_commands(time.monotonic()))
                end = SessionEnd("lost", f"internal error: {type(exc).__name__}: {exc}")
            finally:
                self.session = None
            if end.kind == "done":
                self.exit_reason = "path completed"
                log.info("path completed")
                return 0
            if end.kind == "ended":
                self.exit_reason = end.reason
                log.error("run ended", reason=end.reason)
                return 1
            # Every failure is one path: stop sending, mark lost, close, back off, resync.
            self.link = None
            self.link_state = "lost"
            self.link_losses += 1
            await link.close(polite=False)
            self._event("warning", f"link lost: {end.reason}")
            backoff.session_ended(time.monotonic() - started_s)
            if not await self._wait_backoff(backoff):
                return 1

    async def _wait_backoff(self, backoff: Backoff) -> bool:
        delay = backoff.next_delay_s()
        if delay is None:
            self.exit_reason = f"link lost for good after {backoff.failures} attempts"
            log.error("giving up", attempts=backoff.failures)
            return False
        log.info("reconnecting", delay_s=round(delay, 3), attempt=backoff.failures)
        await asyncio.sleep(delay)
        return True

    def _connected(self, link: Link) -> None:
        ident = link.identity
        model = self._model or ident.subclass.lower() or "p2de"
        if self.loop is None:
            self._model = model
            self.loop = self.plan.make_loop(model, self.cfg)
            self._open_log(model)
            # Start-up garbage (imports, numpy, the compiled controllers) never dies: move it out
            # of the collector's sight so full collections stay short inside control cycles.
            gc.collect()
            gc.freeze()
        self.link_state = "up"
        cfg_packet = link.config
        self.loop.battery = battery_limits(cfg_packet)
        log.info("connected", link=link.describe(), baud=link.baud,
                 firmware=None if cfg_packet is None else cfg_packet.firmware_version,
                 config_packet=cfg_packet is not None, model=self._model)
        self._event("info", f"connected: {link.describe()}")

    async def _close_link(self, *, polite: bool) -> None:
        link, self.link = self.link, None
        if link is not None:
            with contextlib.suppress(Exception):
                await link.close(polite=polite)

    # -- the log ------------------------------------------------------------------------------

    def _open_log(self, model: str) -> None:
        from pioneer_bridge.logs.channels import obstacles_from_world
        from pioneer_bridge.logs.files import run_log_path
        from pioneer_bridge.logs.writer import RunLog

        log_dir = self.cfg.log_dir
        try:
            log_dir.mkdir(parents=True, exist_ok=True)
        except OSError as exc:
            log.error("log directory", path=str(log_dir), error=str(exc))
            return
        path = run_log_path(log_dir, self.log_prefix, datetime.now(UTC))
        plan = self.plan
        try:
            self.runlog = RunLog(
                path, world_path=plan.world_file,
                reference=None if plan.trajectory is None else plan.trajectory.points(),
                obstacles=obstacles_from_world(plan.world) if plan.world is not None else None,
                robot_model=model,
                max_bytes=(None if self.cfg.log_rotate_mb is None
                           else int(self.cfg.log_rotate_mb * 1_000_000)),
                max_age_s=(None if self.cfg.log_rotate_hours is None
                           else self.cfg.log_rotate_hours * 3600.0),
                metadata={"path": plan.description, "link": str(self.cfg.link.url),
                          "controller": plan.controller.name})
        except (OSError, ValueError) as exc:
            log.error("cannot open the run log", path=str(path), error=str(exc))
            self.runlog = None
            return
        log.info("logging", path=str(path))

    def _log_latency(self) -> None:
        """The run's cycle latency p50/p99, in the daemon's messages and the MCAP log."""
        summary = self.latency.summary()
        if summary.count == 0:
            return
        log.info("cycle latency", cycles=summary.count, p50_ms=round(summary.p50_ms or 0, 3),
                 p99_ms=round(summary.p99_ms or 0, 3), max_ms=round(summary.max_ms or 0, 3))
        if self.runlog is not None:
            with contextlib.suppress(Exception):
                self.runlog.log_event(
                    "info", f"cycle latency over the last {min(summary.count, 10_000)} cycles: "
                    f"p50 {summary.p50_ms:.3f} ms, p99 {summary.p99_ms:.3f} ms "
                    f"(max {summary.max_ms:.3f} ms)", time.time_ns())

    def _recover_logs(self) -> None:
        """Recover unfinished logs (no footer: a crash or a kill) left in the log directory."""
        from pioneer_bridge.logs.recover import recover_unfinished

        if not self.cfg.log_dir.is_dir():
            return
        try:
            for result in recover_unfinished(self.cfg.log_dir):
                log.warning("recovered an unfinished log", result=str(result))
        except OSError as exc:
            log.error("log recovery failed", path=str(self.cfg.log_dir), error=str(exc))

    def _close_log(self) -> None:
        if self.runlog is not None:
            with contextlib.suppress(Exception):
                self.runlog.close()

    def _event(self, level: str, message: str) -> None:
        getattr(log, level if level in ("info", "warning", "error") else "info")(message)
        if self.runlog is not None:
            with contextlib.suppress(Exception):
                self.runlog.log_event(level, message, time.time_ns())

    # -- per cycle ------------------------------------------------------------------------------

    def _make_listeners(self) -> list[CycleListener]:
        """The cycle's fan-out, in order: log first (the record of what was sent), then the
        operator's messages, systemd, progress, and the end-of-run rules."""
        listeners: list[CycleListener] = [
            self, self._modes,
            BatteryReporter(lambda: None if self.loop is None else self.loop.battery.low_v,
                            lambda text: self._event("warning", text)),
        ]
        if self.notifier is not None:
            listeners.append(SystemdReporter(
                self.notifier, _watchdog_period_s(), self.status_snapshot,
                lambda: "following the path" if self.plan.trajectory is not None
                else "connected, no path"))
        if self.on_progress is not None:
            listeners.append(ProgressReporter(self.on_progress, self.status_snapshot,
                                              self.progress_every_s))
        if self._until_done is not None:
            listeners.append(self._until_done)
        if self.live is not None:
            from pioneer_bridge.live import LiveView

            view = LiveView.start(self.live, self)  # None (logged): run without it
            if view is not None:
                listeners.append(view)
        return listeners

    def _on_cycle(self, out: CycleOutput, latency_ms: float, log_time_ns: int) -> None:
        assert self.loop is not None
        record = self.loop.record(out, latency_ms)
        self.last_record = record
        now_s = time.monotonic()
        for listener in self._listeners:
            listener.on_cycle(out, record, log_time_ns, now_s)

    def on_cycle(self, out: CycleOutput, record: CycleRecord, log_time_ns: int,
                 now_s: float) -> None:
        """The run log's listener: a failing disk stops logging, never the robot."""
        if out.detour is not None:
            self._event("warning", out.detour.text)
            if out.detour.trajectory is not None and self.runlog is not None:
                with contextlib.suppress(Exception):
                    self.runlog.write_reference(out.detour.trajectory.points(), log_time_ns)
        if self.runlog is None:
            return
        try:
            self.runlog.write_cycle(record, log_time_ns)
        except (OSError, ValueError) as exc:
            log.error("run log write failed; logging stops", error=str(exc))
            self._close_log()
            self.runlog = None

    def _run_ended(self, end: RunEnd) -> None:
        """`UntilDone` decided: end the session, done or not."""
        if self.session is not None:
            self.session.request_end(SessionEnd("done" if end.done else "ended", end.reason))

    # -- status and the control socket ------------------------------------------------------

    def status_snapshot(self) -> Status:
        """The daemon's state now."""
        loop = self.loop
        link = self.link
        decoder: dict[str, int] = {}
        if link is not None:
            decoder = {k: int(v) for k, v in dataclasses.asdict(link.decoder.stats).items()}
            if self.session is not None:
                decoder["malformed_packets"] = self.session.malformed_packets
                decoder["overtaken_sips"] = self.session.overtaken_sips
        pose = None
        if loop is not None and loop.cycles:
            pose = PoseStatus(loop.pose.x_mm, loop.pose.y_mm, math.degrees(loop.pose.th_rad))
        robot = None
        if link is not None:
            robot = {"name": link.identity.name, "class": link.identity.robot_class,
                     "subclass": link.identity.subclass}
        return Status(
            link=self.link_state, url=str(self.cfg.link.url), robot=robot,
            mode=loop.last_mode.value if loop is not None else "stop",
            stop_reason=None if loop is None or loop.last_stop is None else str(loop.last_stop),
            operator_stop=loop.operator_stop if loop is not None else False,
            pose=pose, progress=loop.progress() if loop is not None else None,
            path=self.plan.description, latency=self.latency.summary(), decoder=decoder,
            cycles=loop.cycles if loop is not None else 0, sessions=self.sessions,
            link_losses=self.link_losses,
            log=None if self.runlog is None else str(self.runlog.path),
            motors_enabled=None if self.last_record is None else self.last_record.motors_enabled,
            battery_v=None if self.last_record is None else self.last_record.battery_v,
            state_of_charge_pct=None if self.last_record is None
            else self.last_record.state_of_charge_pct,
            teleop=loop.teleop if loop is not None else False,
            extra={} if self.plan_state is None else {"planning": self.plan_state})

    def status(self) -> dict[str, Any]:
        """`ctl status`."""
        return self.status_snapshot().as_dict()

    def stop(self) -> dict[str, Any]:
        """`ctl stop`: stand still until `resume` (VEL 0, RVEL 0 written now)."""
        if self.loop is None:
            raise RequestError("cmd", "not connected to a robot yet")
        self.loop.operator_stop = True
        self._write_now(self.loop.stop_commands(time.monotonic()))
        self._event("warning", "stop: operator stop (control socket)")
        return {"operator_stop": True}

    def resume(self) -> dict[str, Any]:
        """`ctl resume`: clear the operator stop, enable the motors again (after an e-stop they
        stay disabled until ENABLE 1, §2.1) and clear a battery stop."""
        if self.loop is None:
            raise RequestError("cmd", "not connected to a robot yet")
        self.loop.operator_stop = False
        self.loop.request_enable()
        self._event("info", "resume (control socket)")
        return {"operator_stop": False}

    def teleop(self, on: bool) -> dict[str, Any]:
        """`ctl teleop` / `ctl follow`: drive by `drive` requests, or follow the path again
        (from where the robot is: the closest-point search starts afresh)."""
        loop = self.loop
        if loop is None:
            raise RequestError("cmd", "not connected to a robot yet")
        if not on and self.plan.trajectory is None:
            raise RequestError("cmd", "no path to follow: give one with `ctl path FILE` or "
                                      "`ctl goto X Y`")
        if on == loop.teleop:
            return {"teleop": on}
        loop.set_teleop(on)
        if not on:
            self._adopt(self.plan)  # a fresh navigator on the same path
        self._event("info", "teleop: on, path following paused" if on else
                    "teleop: off, following the path")
        return {"teleop": on}

    def drive(self, v_mm_s: float, w_deg_s: float) -> dict[str, Any]:
        """`ctl drive V W`: one teleop request, good for DEADMAN_S (send them at 5-10 Hz)."""
        from pioneer_bridge.cycle.loop import DEADMAN_S

        loop = self.loop
        if loop is None:
            raise RequestError("cmd", "not connected to a robot yet")
        if not loop.teleop:
            raise RequestError("cmd", "not in teleop: send `teleop` first (`ctl teleop`)")
        limits = self.cfg.limits
        v = max(-limits.max_vel_mm_s, min(limits.max_vel_mm_s, v_mm_s))
        w = max(-limits.max_rvel_deg_s, min(limits.max_rvel_deg_s, w_deg_s))
        loop.drive(v, w, time.monotonic())
        return {"v_mm_s": v, "w_deg_s": w, "deadman_s": DEADMAN_S}

    def load_path(self, file: Path) -> dict[str, Any]:
        """`ctl path FILE`: follow a new world-file or CSV path from where the robot is."""
        here = None
        if self.loop is not None and self.loop.cycles:
            here = (self.loop.pose.x_mm, self.loop.pose.y_mm)
        try:
            plan = load_path_file(file, self.plan, self._model, here)
        except PlanError as exc:
            raise RequestError("file", str(exc)) from None
        return self._adopt(plan)

    def goto(self, x_mm: float, y_mm: float) -> dict[str, Any]:
        """`ctl goto X Y`: plan on the known obstacles from the current pose to (X, Y).

        The goal is checked at once (a clear refusal); the search runs in a worker thread, off
        the control loop, for at most GOTO_PLAN_TIMEOUT_S. Until the plan is ready the robot
        keeps its current behaviour; `ctl status` shows the planning state."""
        if self.planning is not None and not self.planning.done():
            raise RequestError("cmd", f"still {self.plan_state}; wait for it (ctl status)")
        loop = self.loop
        start = (loop.pose.x_mm, loop.pose.y_mm) if loop is not None and loop.cycles else (
            self.plan.start.x_mm, self.plan.start.y_mm)
        goal = (x_mm, y_mm)
        try:
            check_goal(self.plan, start, goal)
        except PlanError as exc:
            raise RequestError("x_mm", str(exc)) from None
        self.plan_state = f"planning a path to ({x_mm:.0f}, {y_mm:.0f}) mm"
        self._event("info", self.plan_state)
        self.planning = asyncio.get_running_loop().create_task(self._plan_goto(start, goal))
        return {"planning": True, "goal_mm": [x_mm, y_mm],
                "note": "the robot keeps its current behaviour until the plan is ready"}

    async def _plan_goto(self, start: tuple[float, float], goal: tuple[float, float]) -> None:
        try:
            async with asyncio.timeout(GOTO_PLAN_TIMEOUT_S):  # not wait_for: see `_cancel`
                plan = await asyncio.to_thread(plan_goto, self.plan, start, goal, self._model)
        except TimeoutError:
            self.plan_state = (f"goto ({goal[0]:.0f}, {goal[1]:.0f}) refused: planning took "
                               f"longer than {GOTO_PLAN_TIMEOUT_S:g} s")
            self._event("error", self.plan_state)
            return
        except PlanError as exc:
            self.plan_state = f"goto ({goal[0]:.0f}, {goal[1]:.0f}) refused: {exc}"
            self._event("error", self.plan_state)
            return
        self.plan_state = None
        self._adopt(plan)

    def _adopt(self, plan: RunPlan) -> dict[str, Any]:
        from pioneer_bridge.logs.channels import obstacles_from_world

        world_changed = plan.world is not self.plan.world
        self.plan = plan
        assert plan.trajectory is not None
        if self.loop is not None:
            self.loop.set_navigator(plan.make_navigator(self._model or "p2de"),
                                    plan.trajectory.n + 1, plan.trajectory)
            if world_changed:
                self.loop.replanner = plan.make_replanner(self._model or "p2de")
                if self.loop.envelope is not None:
                    self.loop.envelope.set_known_obstacles(plan.known_shapes())
            if self._until_done is not None:
                self._until_done.new_path(self.loop.robot_t_s)
        if self.runlog is not None:
            now_ns = time.time_ns()
            with contextlib.suppress(Exception):
                self.runlog.write_reference(plan.trajectory.points(), now_ns)
                if world_changed and plan.world is not None:
                    self.runlog.write_obstacles(obstacles_from_world(plan.world), now_ns)
        self._event("info", f"new path: {plan.description}")
        return {"path": plan.description, "points": plan.trajectory.n + 1,
                "length_mm": round(plan.trajectory.length_mm(), 1)}

    def _write_now(self, data: bytes) -> None:
        if self.link is not None:
            self.link.send(data)  # a failure is logged by the link; the session then ends


def battery_limits(config: Any) -> Any:
    """The CONFIG packet's low-battery and shutdown voltages (decivolts, docs/p2os.md §5.1)."""
    from pioneer_bridge.cycle.loop import BatteryLimits

    def volts(dv: int | None) -> float | None:
        return dv / 10.0 if dv else None

    if config is None:
        return BatteryLimits()
    return BatteryLimits(low_v=volts(config.low_battery_dv),
                         shutdown_v=volts(config.shutdown_voltage_dv))


def _watchdog_period_s() -> float | None:
    from pioneer_bridge.sdnotify import watchdog_interval_s

    interval = watchdog_interval_s()
    return None if interval is None else interval / 2.0


def load_run_config(args: argparse.Namespace) -> DaemonConfig:
    """The configuration file with the command-line flags on top (ConfigError on problems)."""
    cfg = load_config(args.config, explicit=args.config is not None)
    return apply_overrides(cfg, connect=args.connect, world=args.world, csv=args.path,
                           controller=args.controller, log_dir=args.log_dir, socket=args.socket)


def main_from_args(args: argparse.Namespace) -> int:
    """`pioneer-bridge run`; a Ctrl-C while it is still starting (nothing connected yet) exits
    quietly with 130, as shells expect."""
    try:
        return _run(args)
    except KeyboardInterrupt:
        return 130


def _run(args: argparse.Namespace) -> int:
    configure_logging()
    try:
        cfg = load_run_config(args)
        plan = build_plan(cfg)
    except (ConfigError, PlanError) as exc:
        print(f"pioneer-bridge run: {exc}", file=sys.stderr)
        return 2
    from pioneer_bridge.sdnotify import Notifier

    try:
        notifier = Notifier.from_environment()
    except ValueError as exc:
        print(f"pioneer-bridge run: {exc}", file=sys.stderr)
        return 2
    log.info("starting", link=str(cfg.link.url), path=plan.description,
             controller=plan.controller.name, config=str(cfg.source) if cfg.source else None)
    daemon = Daemon(cfg, plan, until_done=args.until_done, notifier=notifier,
                    live=getattr(args, "live", None))
    try:
        return asyncio.run(daemon.run())
    except KeyboardInterrupt:  # a Ctrl-C before the signal handlers were installed
        return 0
    except Exception as exc:  # a bug: the robot was stopped on the way out (Daemon.run)
        log.exception("daemon failed", error=f"{type(exc).__name__}: {exc}")
        return 1
    finally:
        notifier.close()
