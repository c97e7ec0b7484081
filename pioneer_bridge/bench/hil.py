"""--hil: the real daemon against the emulator over TCP, as a user would run them.

For each scenario and fuzzy controller, two processes are started:

    pioneer-sim --world W --tcp 127.0.0.1:0 --speed K --truth-log DIR/<run>.truth.mcap
    pioneer-bridge run --config EMPTY.toml --connect tcp://127.0.0.1:PORT --world W
                       --controller default|paper --log-dir TMP --until-done

(the port is the one pioneer-sim prints on its ready line; the empty configuration file keeps
the daemon on its defaults whatever configuration the machine has). The daemon ends the run
itself when the path is done; a run that has not ended within its time limit (simulated) is
stopped with SIGINT, which the daemon handles as a clean shutdown (robot stopped, log closed).
The daemon's MCAP log becomes DIR/<scenario>-<controller>.mcap and the same metrics are
computed from it:

- poses, speed and mode from the daemon's ``/pioneer/cycle`` (its odometry in the world frame;
  the emulator's odometry is noise-free unless asked, so this is the true pose to within the
  SIP's quantisation); time is the SIP count x 100 ms of simulated time (the emulator's SIP
  period is simulated time, and the daemon's ``t_s`` is host time, K times slower);
- contacts from the emulator's truth log (``/sim/truth`` contact flag: onsets per obstacle),
  which is the ground truth, whatever the daemon believed.

pure-pursuit is an in-process baseline only (the daemon runs the fuzzy navigator), so it is
skipped here with a note.
"""

from __future__ import annotations

import json
import re
import shutil
import subprocess
import sys
import tempfile
import time
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from pioneer_bridge.bench.controllers import build_reference, config_name_of, output_label
from pioneer_bridge.bench.jobs import (
    JobResult,
    body_of,
    count_interventions,
    failed_row,
    meets_goals,
)
from pioneer_bridge.bench.metrics import RunTrace, compute_metrics
from pioneer_bridge.bench.pool import Progress
from pioneer_bridge.bench.runner import CYCLE_S, reference_array, time_limit_for
from pioneer_bridge.bench.suites import Scenario
from pioneer_bridge.bench.tune import toml_text
from pioneer_bridge.cycle.blocked import DetourRules
from pioneer_bridge.envelope import EnvelopeConfig, non_default
from pioneer_bridge.processes import start_bridge, start_sim, stop_process
from sim.world import load_world

#: The envelope the daemon runs with when its configuration file has no [envelope] table.
DAEMON_ENVELOPE = EnvelopeConfig()
#: The detour rules the daemon runs with when its configuration file has no [detour] table.
DAEMON_DETOURS = DetourRules()


class HilError(RuntimeError):
    """A HIL run could not be carried out (names the process and what it said)."""


@dataclass(frozen=True, slots=True)
class HilRun:
    """The files and facts of one finished HIL run."""

    daemon_log: Path
    truth_log: Path
    daemon_exit: int | None
    timed_out: bool
    wall_s: float
    #: robot time the emulator's clock slipped because its host did not run it on time (its
    #: world stopped meanwhile; `sim.io.MAX_LATE_S`), None if its log does not say
    emulator_slipped_s: float | None = None


def daemon_config(envelope: EnvelopeConfig, detour: DetourRules = DAEMON_DETOURS) -> str:
    """The daemon's configuration file for a run: its defaults, whatever the machine has
    installed, but for the envelope and the detour rules bench was given."""
    tables = {name: changed for name, changed in
              (("envelope", non_default(envelope)), ("detour", non_default(detour))) if changed}
    return toml_text(tables, ["pioneer-bridge bench --hil: daemon defaults"])


def run_processes(
    world_path: Path,
    config_name: str,
    out_stem: Path,
    speed: float,
    limit_s: float,
    fault: str = "",
    envelope: EnvelopeConfig = DAEMON_ENVELOPE,
    detour: DetourRules = DAEMON_DETOURS,
) -> HilRun:
    """Start the emulator and the daemon, wait for the daemon to finish, collect the logs."""
    truth = out_stem.with_suffix(".truth.mcap")
    truth.unlink(missing_ok=True)
    t0 = time.perf_counter()
    with tempfile.TemporaryDirectory(prefix="bench-hil-") as tmp:
        sim = start_sim(world_path, speed=speed, truth_log=truth, fault=fault,
                        stderr_path=Path(tmp) / "sim.log")
        try:
            config = Path(tmp) / "bench-config.toml"
            config.write_text(daemon_config(envelope, detour), encoding="utf-8")
            err_path = Path(tmp) / "daemon.log"
            daemon = start_bridge(
                ["run", "--config", str(config), "--connect", sim.url, "--world",
                 str(world_path), "--controller", config_name, "--log-dir", tmp,
                 "--until-done"],
                err_path,
            )
            timed_out = False
            try:
                daemon.wait(timeout=limit_s / speed + 15.0)
            except subprocess.TimeoutExpired:
                timed_out = True
            code = stop_process(daemon)
            logs = sorted(Path(tmp).glob("*.mcap"))
            if not logs:
                tail = err_path.read_text(errors="replace").strip().splitlines()[-3:]
                raise HilError(f"the daemon (exit {code}) wrote no log: {' | '.join(tail)}")
            dest = out_stem.with_suffix(".mcap")
            dest.unlink(missing_ok=True)
            shutil.copyfile(logs[0], dest)
        finally:
            sim.stop()
        slipped = emulator_slipped_s(sim.stderr_path.read_text(errors="replace"))
    return HilRun(dest, truth, code, timed_out, time.perf_counter() - t0, slipped)


def emulator_slipped_s(sim_log: str) -> float | None:
    """The robot time the emulator's clock slipped over a run, from its log's last
    "client disconnected" line (None if there is none)."""
    found = re.findall(r"time_slipped_s=([0-9.]+)", sim_log)
    return float(found[-1]) if found else None


def read_topic(path: Path, topic: str) -> list[dict[str, Any]]:
    """Every JSON message of one topic, in log-time order (a log without footer is recovered)."""
    from mcap.reader import make_reader

    from pioneer_bridge.logs.recover import has_footer, recover_bytes

    data = path.read_bytes()
    if not has_footer(path):
        data, _ = recover_bytes(data)
    import io

    reader = make_reader(io.BytesIO(data))
    return [
        json.loads(m.data) for _, _, m in reader.iter_messages(topics=[topic], log_time_order=True)
    ]


def trace_from_cycles(cycles: Sequence[dict[str, Any]]) -> RunTrace:
    """The metrics' trace from the daemon's cycles: time is the cycle's robot time (SIP periods,
    lost SIPs counted), or the SIP count x 100 ms in a log that has none."""
    n = len(cycles)
    if n == 0:
        raise HilError("the daemon's log has no /pioneer/cycle message")
    robot_t = [c.get("robot_t_s") for c in cycles]
    t_s = (np.array(robot_t, dtype=np.float64) if all(t is not None for t in robot_t)
           else np.arange(n, dtype=np.float64) * CYCLE_S)
    return RunTrace(
        t_s,
        np.array([float(c["x_mm"]) for c in cycles]),
        np.array([float(c["y_mm"]) for c in cycles]),
        np.radians(np.array([float(c["th_deg"]) for c in cycles])),
        np.array([float(c["v_mm_s"]) for c in cycles]),
        tuple(str(c["mode"]) for c in cycles),
    )


def truth_contacts(samples: Sequence[dict[str, Any]]) -> int:
    """Contact onsets in the emulator's truth log (a new obstacle or a new touch)."""
    count = 0
    prev: Any = None
    for s in samples:
        now = s.get("contact_obstacle") if s.get("contact") else None
        if now is not None and now != prev:
            count += 1
        prev = now
    return count


def run_hil_one(
    scenario: Scenario,
    controller: str,
    out_dir: Path,
    speed: float,
    plot: str,
    index: int,
    fault: str = "",
    envelope: EnvelopeConfig = DAEMON_ENVELOPE,
    detour: DetourRules = DAEMON_DETOURS,
) -> JobResult:
    """One scenario with one fuzzy controller through real bytes."""
    t0 = time.perf_counter()
    world = load_world(scenario.world_path)
    reference = reference_array(build_reference(world, config_name_of(controller)))
    limit_s = time_limit_for(reference)
    stem = out_dir / f"{scenario.name}-{output_label(controller)}"
    run = run_processes(scenario.world_path, config_name_of(controller), stem, speed, limit_s,
                        fault=fault, envelope=envelope, detour=detour)
    cycles = read_topic(run.daemon_log, "/pioneer/cycle")
    logged_ref = read_topic(run.daemon_log, "/pioneer/reference")
    if logged_ref:  # measured against the path given, as in-process; detours are logged after it
        reference = np.asarray(logged_ref[0]["points"], dtype=float)
    trace = trace_from_cycles(cycles)
    metrics = compute_metrics(
        trace, reference, world.obstacles, time_limit_s=limit_s, body=body_of(world)
    )
    truth = read_topic(run.truth_log, "/sim/truth") if run.truth_log.exists() else []
    if truth:
        from dataclasses import replace

        metrics = replace(metrics, contacts=truth_contacts(truth))
    row = metrics.result_row(scenario.name, controller)
    png = None
    if plot == "all" or (plot == "failures" and not meets_goals(metrics)):
        from pioneer_bridge.logs.plot import plot_run

        png = str(
            plot_run(
                run.daemon_log,
                stem.with_suffix(".png"),
                width_px=1200,
                height_px=600,
                title=f"{scenario.name} - {controller} (hil)",
            )
        )
    if run.timed_out:
        reason = "time limit (daemon stopped with SIGINT)"
    else:
        reason = f"daemon exit {run.daemon_exit}"
    return JobResult(
        index,
        row,
        metrics,
        reason,
        len(cycles),
        time.perf_counter() - t0,
        metrics.contacts,
        str(run.daemon_log),
        png,
        interventions=count_interventions(cycles),
        detours=max(len(logged_ref) - 1, 0),
        emulator_slipped_s=run.emulator_slipped_s,
    )


def run_hil(
    scenarios: Sequence[Scenario],
    controllers: Sequence[str],
    out_dir: Path,
    speed: float = 20.0,
    plot: str = "all",
    fault: str = "",
    envelope: EnvelopeConfig = DAEMON_ENVELOPE,
    detour: DetourRules = DAEMON_DETOURS,
) -> list[JobResult]:
    """Every scenario with every fuzzy controller, one HIL run at a time."""
    fuzzy = [c for c in controllers if c != "pure-pursuit"]
    if len(fuzzy) != len(controllers):
        print(
            "--hil: pure-pursuit runs in-process only (the daemon runs the fuzzy navigator); "
            "skipped",
            file=sys.stderr,
        )
    pairs = [(s, c) for s in scenarios for c in fuzzy]
    progress = Progress(len(pairs), label="hil runs") if len(pairs) > 1 else None
    results: list[JobResult] = []
    for i, (scenario, controller) in enumerate(pairs):
        t0 = time.perf_counter()
        try:
            results.append(run_hil_one(scenario, controller, out_dir, speed, plot, i,
                                       fault=fault, envelope=envelope, detour=detour))
        except Exception as exc:  # one broken run must not end the suite
            results.append(
                JobResult(
                    i,
                    failed_row(scenario.name, controller),
                    None,
                    "error",
                    0,
                    time.perf_counter() - t0,
                    0,
                    None,
                    None,
                    error=f"{type(exc).__name__}: {exc}",
                )
            )
        if progress:
            progress.advance()
    return results
