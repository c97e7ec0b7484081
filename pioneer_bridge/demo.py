"""`pioneer-bridge demo`: the emulator on a built-in world, the daemon against it, a summary.

The emulator (`pioneer-sim`) runs as a separate process, as a user would start it (the daemon
never imports the emulator's server or I/O): TCP on an ephemeral 127.0.0.1 port, a fast time
scale, its ground truth written to a truth log. The daemon runs in this process until the path
is done, printing a progress line; then the summary (completion, contacts from the emulator's
truth log, tracking error, avoidance rate) and the MCAP log plus a PNG plot in the output dir.
"""

from __future__ import annotations

import asyncio
import json
import math
import sys
import tempfile
import time
from collections.abc import Sequence
from dataclasses import replace
from importlib import resources
from pathlib import Path
from typing import IO, Any, TextIO

from pioneer_bridge.config import DaemonConfig, LinkSettings, PathSource
from pioneer_bridge.processes import SimStartError, start_sim
from pioneer_bridge.url import TcpUrl, parse_link_url


def builtin_world(name: str = "circle_obstacles.toml") -> Path:
    """A world shipped with the emulator package (sim/worlds)."""
    path = Path(str(resources.files("sim").joinpath("worlds", name)))
    if not path.is_file():
        raise FileNotFoundError(f"built-in world {name} not found at {path}")
    return path


# -- truth log ---------------------------------------------------------------------------------


def read_truth(path: Path) -> list[dict[str, Any]]:
    """The emulator's `/sim/truth` samples (empty if the file is missing or unreadable).

    A file cut short (the emulator was killed) has no footer: the log recovery salvages its
    complete chunks in memory, so the samples before the cut are still returned.
    """
    import io

    from mcap.reader import make_reader

    if not path.is_file():
        return []

    def messages(stream: IO[bytes]) -> list[dict[str, Any]]:
        return [json.loads(message.data) for _schema, _channel, message in
                make_reader(stream).iter_messages(topics=["/sim/truth"])]

    data = path.read_bytes()
    try:
        return messages(io.BytesIO(data))
    except Exception:
        pass
    try:
        from pioneer_bridge.logs.recover import recover_bytes

        return messages(io.BytesIO(recover_bytes(data)[0]))
    except Exception:
        return []


def contact_episodes(truth: Sequence[dict[str, Any]]) -> list[str]:
    """One entry (obstacle name) per contact episode in the truth log."""
    episodes: list[str] = []
    previous = False
    for sample in truth:
        contact = bool(sample.get("contact"))
        if contact and not previous:
            episodes.append(str(sample.get("contact_obstacle") or "?"))
        previous = contact
    return episodes


def read_cycles(path: Path) -> list[dict[str, Any]]:
    """The daemon log's `/pioneer/cycle` records."""
    from mcap.reader import make_reader

    with open(path, "rb") as f:
        return [json.loads(m.data) for _s, _c, m in
                make_reader(f).iter_messages(topics=["/pioneer/cycle"])]


# -- summary -----------------------------------------------------------------------------------


def summarize(cycles: Sequence[dict[str, Any]], reference: Sequence[Sequence[float]],
              world: Any, truth: Sequence[dict[str, Any]], daemon_done: bool,
              time_limit_s: float, speed: float = 1.0) -> tuple[list[str], bool]:
    """The one-screen summary lines and whether the path was completed.

    ``daemon_done``: the daemon ended because the navigator reported the end of the path; the
    metrics then check that the robot really is there (within 200 mm of G_N, docs/benchmark.md).
    ``speed``: emulator time per wall second.
    """
    episodes = contact_episodes(truth)
    names = f" ({', '.join(sorted(set(episodes)))})" if episodes else ""
    body = [f"contacts:         {len(episodes)}{names}"
            + ("  [emulator truth log]" if truth else "  [no truth log]")]
    completed = daemon_done
    if not cycles:
        body.append("no control cycles were logged")
    else:
        try:
            lines, metrics_completed = _bench_metrics(cycles, reference, world, time_limit_s,
                                                      speed)
            completed = daemon_done and metrics_completed
        except ImportError:
            lines = _simple_metrics(cycles, reference, world)
        body += lines
        body.append(f"envelope:         {_interventions(cycles)}")
        body.append(f"cycles:           {len(cycles)} over "
                    f"{_robot_time_s(cycles[-1], speed):.1f} s of robot time")
        behind = fell_behind(cycles)
        if behind is not None:
            body.append(f"fell behind:      {behind}")
    if episodes:
        completed = False
        verdict = f"NO: the robot touched an obstacle {len(episodes)} time(s)"
    elif completed:
        verdict = "yes"
    elif daemon_done:
        verdict = "NO (the navigator reported the end, but the robot is not at the end of path)"
    else:
        verdict = "NO"
    return [f"completed:        {verdict}", *body], completed


def _robot_time_s(cycle: dict[str, Any], speed: float) -> float:
    """The cycle's robot time (the daemon's robot clock; an older log: wall time x speed)."""
    robot = cycle.get("robot_t_s")
    return float(robot) if robot is not None else float(cycle["t_s"]) * speed


def fell_behind(cycles: Sequence[dict[str, Any]]) -> str | None:
    """How often the daemon fell behind its robot: SIPs that a newer one overtook, after the
    first cycle (before it they are the SIPs owed from before the session); None if never."""
    runs = [int(c.get("overtaken_sips") or 0) for c in cycles[1:]]
    runs = [n for n in runs if n > 0]
    if not runs:
        return None
    sips_word = "SIP" if sum(runs) == 1 else "SIPs"
    cycles_word = "cycle" if len(runs) == 1 else "cycles"
    return (f"{sum(runs)} {sips_word} overtaken in {len(runs)} {cycles_word}, at most "
            f"{max(runs)} at once"
            " (the envelope then checked each command longer, docs/daemon.md)")


def _interventions(cycles: Sequence[dict[str, Any]]) -> str:
    """How often the safety envelope changed the command, by kind."""
    kinds: dict[str, int] = {}
    for c in cycles:
        kind = c.get("limiter")
        if kind not in (None, "none"):
            kinds[kind] = kinds.get(kind, 0) + 1
    if not kinds:
        return "never changed a command"
    total = sum(kinds.values())
    detail = ", ".join(f"{k} {n}" for k, n in sorted(kinds.items()))
    return f"changed the command in {total} of {len(cycles)} cycles ({detail})"


def _bench_metrics(cycles: Sequence[dict[str, Any]], reference: Sequence[Sequence[float]],
                   world: Any, time_limit_s: float, speed: float) -> tuple[list[str], bool]:
    import numpy as np

    from pioneer_bridge.bench.metrics import RunTrace, compute_metrics

    trace = RunTrace(
        t_s=np.array([_robot_time_s(c, speed) for c in cycles], dtype=float),
        x_mm=np.array([c["x_mm"] for c in cycles], dtype=float),
        y_mm=np.array([c["y_mm"] for c in cycles], dtype=float),
        th_rad=np.radians(np.array([c["th_deg"] for c in cycles], dtype=float)),
        v_mm_s=np.array([c["v_mm_s"] for c in cycles], dtype=float),
        mode=tuple(str(c["mode"]) for c in cycles),
    )
    m = compute_metrics(trace, reference, list(world.obstacles) if world is not None else [],
                        time_limit_s=time_limit_s)
    rate = "n/a (no obstacle on the path)" if m.avoidance_rate is None else \
        f"{m.avoidance_rate * 100:.0f} % ({m.avoided}/{m.encountered} unforeseen obstacles)"
    track = "n/a" if m.rms_mm is None else (
        f"RMS {m.rms_mm:.1f} mm, max {m.max_mm:.1f} mm, {m.tracking_error_pct:.1f} % of body "
        f"length")
    return [f"tracking error:   {track}  [free stretches, docs/benchmark.md]",
            f"avoidance rate:   {rate}",
            "min clearance:    " + ("n/a" if m.min_clearance_mm is None
                                    else f"{m.min_clearance_mm:.0f} mm"),
            "metrics:          pioneer_bridge.bench.metrics on the daemon's odometry"], m.completed


def _simple_metrics(cycles: Sequence[dict[str, Any]], reference: Sequence[Sequence[float]],
                    world: Any) -> list[str]:
    ref = [(float(p[0]), float(p[1])) for p in reference]
    errors = [min(math.hypot(c["x_mm"] - x, c["y_mm"] - y) for x, y in ref[::5])
              for c in cycles if c["mode"] == "track"]
    rms = math.sqrt(sum(e * e for e in errors) / len(errors)) if errors else float("nan")
    avoid = sum(1 for c in cycles if c["mode"] == "avoid")
    return [f"tracking error:   RMS {rms:.1f} mm over track cycles  [simple metric: the "
            f"benchmark's metrics module is not available]",
            f"avoidance:        {avoid} cycles in avoid mode  [simple metric]"]


# -- the demo ----------------------------------------------------------------------------------


def run_demo(*, world: Path | None, speed: float, controller: str, output_dir: Path,
             timeout_s: float) -> int:
    """Run the demo; 0 when the path was completed, 1 when not, 2 when it could not start."""
    from pioneer_bridge.daemon import Daemon, configure_logging
    from pioneer_bridge.errors import PlanError
    from pioneer_bridge.plan import build_plan

    quiet_log = output_dir / "pioneer-demo-daemon.log"
    output_dir.mkdir(parents=True, exist_ok=True)
    world_path = world if world is not None else builtin_world()
    with tempfile.TemporaryDirectory(prefix="pioneer-demo-") as tmp:
        truth_path = Path(tmp) / "truth.mcap"
        cfg = DaemonConfig(controller=controller, path=PathSource(world=world_path),
                           log_dir=output_dir)
        try:
            plan = build_plan(cfg)
        except PlanError as exc:
            print(f"pioneer-bridge demo: {exc}", file=sys.stderr)
            return 2
        try:
            sim = start_sim(world_path, speed=speed, truth_log=truth_path,
                            stderr_path=Path(tmp) / "sim.log")
        except (SimStartError, OSError) as exc:
            print(f"pioneer-bridge demo: {exc}", file=sys.stderr)
            return 2
        print(f"emulator: {world_path.name} at {speed:g}x real time on {sim.url}")
        cfg = replace(cfg, link=LinkSettings(url=_tcp(sim.url), max_reconnects=3))
        with open(quiet_log, "w") as daemon_log:
            configure_logging(daemon_log)  # the daemon's own messages go to a file here
            progress = _Progress(sys.stdout)
            daemon = Daemon(cfg, plan, until_done=True, on_progress=progress.show,
                            progress_every_s=0.25,
                            log_prefix="demo")
            started = time.monotonic()
            try:
                code = asyncio.run(_run_with_timeout(daemon, timeout_s))
            finally:
                sim.stop()
                progress.done()
                configure_logging()  # back to stderr: the file is about to be closed
        elapsed_s = time.monotonic() - started
        truth = read_truth(truth_path)
        log_path = None if daemon.runlog is None else Path(daemon.runlog.path)
        cycles = read_cycles(log_path) if log_path is not None and log_path.is_file() else []
        reference = plan.trajectory.points() if plan.trajectory is not None else []
        print()
        print(f"pioneer-bridge demo: {plan.description}, controller {plan.controller.name}")
        lines, completed = summarize(cycles, reference, plan.world, truth, code == 0,
                                     time_limit_s=timeout_s * speed, speed=speed)
        for line in lines:
            print("  " + line)
        print(f"  wall time:        {elapsed_s:.1f} s (daemon exit: {daemon.exit_reason})")
        if log_path is not None:
            print(f"  MCAP log:         {log_path}")
            png = log_path.with_suffix(".png")
            try:
                from pioneer_bridge.logs.plot import plot_run

                plot_run(log_path, png, title=f"pioneer-bridge demo: {world_path.name}")
                print(f"  plot:             {png}")
            except Exception as exc:  # the plot is a bonus; the run's result stands
                print(f"  plot:             failed ({exc})")
        print(f"  daemon messages:  {quiet_log}")
    return 0 if completed else 1


def _tcp(url: str) -> TcpUrl:
    parsed = parse_link_url(url)
    assert isinstance(parsed, TcpUrl)
    return parsed


async def _run_with_timeout(daemon: Any, timeout_s: float) -> int:
    task = asyncio.create_task(daemon.run())
    try:
        return int(await asyncio.wait_for(asyncio.shield(task), timeout_s))
    except TimeoutError:
        daemon.exit_reason = f"timed out after {timeout_s:g} s"
        daemon.request_shutdown()
        await task
        return 1


class _Progress:
    """One progress line, rewritten in place on a terminal, printed now and then otherwise."""

    def __init__(self, stream: TextIO) -> None:
        self.stream = stream
        self.tty = stream.isatty()
        self._last_print = -math.inf
        self._shown = False

    def show(self, status: Any) -> None:
        text = status.one_line()
        if self.tty:
            self.stream.write("\r" + text[:150].ljust(150))
            self.stream.flush()
            self._shown = True
        elif time.monotonic() - self._last_print >= 2.0:
            self._last_print = time.monotonic()
            self.stream.write(text + "\n")
            self.stream.flush()

    def done(self) -> None:
        if self.tty and self._shown:
            self.stream.write("\n")
            self.stream.flush()

