"""One benchmark job: a scenario run by one controller, its metrics, its MCAP log and PNG figure.

Jobs and their results are plain picklable data, so the process pool can run them on any core.
Per-process caches (controller configurations, compiled fuzzy systems, built references) make
the second and later jobs of a worker cheap.
"""

from __future__ import annotations

import time
import traceback
from collections.abc import Sequence
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path
from typing import Any

import numpy as np

from pioneer_bridge.bench.controllers import (
    build_reference,
    config_name_of,
    make_navigator,
    make_replanner,
    output_label,
)
from pioneer_bridge.bench.linkmodel import LinkModel
from pioneer_bridge.bench.metrics import RESULT_KEYS, BodySpec, ScenarioMetrics, compute_metrics
from pioneer_bridge.bench.report import shortfalls
from pioneer_bridge.bench.runner import (
    Episode,
    RunOptions,
    RunOutcome,
    reference_array,
    run_batch,
)
from pioneer_bridge.control.trajectory import Trajectory
from pioneer_bridge.cycle.blocked import DetourRules
from pioneer_bridge.envelope import EnvelopeConfig
from pioneer_bridge.logs.record import CycleRecord
from sim.world import World, load_world

LOG_EPOCH_NS = 1_700_000_000 * 10**9  # log_time of t_s = 0: a fixed epoch keeps logs reproducible


@dataclass(frozen=True, slots=True)
class Job:
    """Run ``controller`` on the world file of ``scenario``; write outputs under ``out_dir``."""

    index: int
    scenario: str
    world_path: str
    controller: str
    out_dir: str | None
    write_log: bool = True
    plot: str = "all"  # "all" | "failures" | "none"
    seed: int = 0
    sonar_cones: bool = False
    link: LinkModel = LinkModel()
    envelope: EnvelopeConfig = EnvelopeConfig()  # the daemon's defaults unless bench is told
    detour: DetourRules = DetourRules()  # likewise


@dataclass(frozen=True, slots=True)
class JobResult:
    """A job's results.json row plus what the table and the notes need."""

    index: int
    row: dict[str, Any]
    metrics: ScenarioMetrics | None
    end_reason: str
    cycles: int
    wall_s: float
    sim_contacts: int
    log_path: str | None
    png_path: str | None
    error: str | None = None
    #: cycles in which the envelope changed the command (slowed, turn limited, stopped)
    interventions: int | None = None
    #: detours the robot was sent on (new references after the one it was given)
    detours: int | None = None
    #: --hil: robot time the emulator's clock slipped (its host fell behind), else None
    emulator_slipped_s: float | None = None


def failed_row(scenario: str, controller: str) -> dict[str, Any]:
    """The results.json row of a run that could not run (every figure null, not completed)."""
    row: dict[str, Any] = dict.fromkeys(RESULT_KEYS)
    row.update(scenario=scenario, controller=controller, completed=False)
    return row


@lru_cache(maxsize=64)
def _world(path: str) -> World:
    return load_world(path)


@lru_cache(maxsize=64)
def _reference(path: str, config_name: str) -> Trajectory:
    return build_reference(_world(path), config_name)


def body_of(world: World) -> BodySpec:
    """The metrics' body rectangle for the world's robot model (docs/p2os.md §6.1)."""
    from protocol.robots import robot_params

    p = robot_params(world.robot.model)
    return BodySpec(p.length_front_mm, p.length_rear_mm, p.width_mm)


def _error_result(job: Job, exc: BaseException, t0: float) -> JobResult:
    detail = "".join(traceback.format_exception_only(type(exc), exc)).strip()
    return JobResult(
        job.index,
        failed_row(job.scenario, job.controller),
        None,
        "error",
        0,
        time.perf_counter() - t0,
        0,
        None,
        None,
        error=detail,
    )


def _episode(job: Job) -> Episode:
    world = _world(job.world_path)
    trajectory = _reference(job.world_path, config_name_of(job.controller))
    navigator = make_navigator(job.controller, trajectory, world.robot.model)
    options = RunOptions(
        seed=job.seed,
        record_cycles=True,  # the envelope's interventions are counted from them
        link=job.link,
        envelope=job.envelope,
        detour=job.detour,
    )
    return Episode(world, navigator, trajectory, options,
                   replanner=make_replanner(job.controller, world))


def _finish(job: Job, episode: Episode, outcome: RunOutcome, wall_s: float) -> JobResult:
    world = episode.world
    reference = reference_array(episode.trajectory)
    metrics = compute_metrics(
        outcome.trace,
        reference,
        world.obstacles,
        time_limit_s=outcome.time_limit_s,
        body=body_of(world),
    )
    row = metrics.result_row(job.scenario, job.controller)
    log_path = png_path = None
    if job.out_dir is not None:
        stem = Path(job.out_dir) / f"{job.scenario}-{output_label(job.controller)}"
        if job.write_log:
            log_path = str(
                write_log(
                    stem.with_suffix(".mcap"), world, reference, outcome.records, job.sonar_cones,
                    outcome.detours,
                )
            )
        if job.plot == "all" or (job.plot == "failures" and not meets_goals(metrics)):
            title = f"{job.scenario} - {job.controller}"
            png = write_plot(stem.with_suffix(".png"), world, reference, outcome.records, title,
                             outcome.detours)
            png_path = str(png)
    return JobResult(
        job.index,
        row,
        metrics,
        outcome.end_reason,
        len(outcome.trace.t_s),
        wall_s,
        outcome.sim_contacts,
        log_path,
        png_path,
        interventions=count_interventions(outcome.records),
        detours=len(outcome.detours),
    )


INTERVENTIONS = ("slowed", "stopped", "turn limited")


def count_interventions(records: Sequence[CycleRecord] | Sequence[dict[str, Any]]) -> int:
    """Cycles in which the envelope changed the command (the record's ``limiter``)."""
    return sum(1 for r in records
               if (r.get("limiter") if isinstance(r, dict) else r.limiter) in INTERVENTIONS)


def run_job(job: Job) -> JobResult:
    """Run one job; exceptions become a failed result naming the error, never a crash."""
    t0 = time.perf_counter()
    try:
        episode = _episode(job)
        outcome = run_batch([episode])[0]
        return _finish(job, episode, outcome, time.perf_counter() - t0)
    except Exception as exc:  # a broken scenario must not take the suite down
        return _error_result(job, exc, t0)


def run_jobs_batched(jobs: Sequence[Job]) -> list[JobResult]:
    """Run several jobs in lockstep, fuzzy navigators sharing one batched evaluation a cycle.

    A job that fails to set up gets its error result; if the lockstep run itself fails, every
    job is rerun alone so that the error is pinned on the one that caused it.
    """
    t0 = time.perf_counter()
    results: dict[int, JobResult] = {}
    ready: list[tuple[Job, Episode]] = []
    for job in jobs:
        try:
            ready.append((job, _episode(job)))
        except Exception as exc:
            results[job.index] = _error_result(job, exc, t0)
    try:
        outcomes = run_batch([e for _, e in ready], batched=True)
    except Exception:
        return [results.get(j.index) or run_job(j) for j in jobs]
    share = (time.perf_counter() - t0) / max(1, len(ready))
    for (job, episode), outcome in zip(ready, outcomes, strict=True):
        t1 = time.perf_counter()
        try:
            results[job.index] = _finish(job, episode, outcome, share + time.perf_counter() - t1)
        except Exception as exc:
            results[job.index] = _error_result(job, exc, t1)
    return [results[j.index] for j in jobs]


def meets_goals(m: ScenarioMetrics) -> bool:
    """The run meets every goal of `pioneer_bridge.bench.report.shortfalls`."""
    return not shortfalls(m.result_row("", ""), m.rejoined)


def _cycle_log_time_ns(t_s: float) -> int:
    return LOG_EPOCH_NS + int(round(t_s * 1e9))


def write_log(
    path: Path,
    world: World,
    reference: np.ndarray,
    records: list[CycleRecord],
    sonar_cones: bool = False,
    detours: Sequence[tuple[float, Trajectory]] = (),
) -> Path:
    """The run as the daemon would log it (``RunLog``, same ``/pioneer/cycle`` channel; each
    detour's reference written after the cycle that took it, as the daemon writes it).

    The log is written after the run, so the daemon's once-a-second flush (crash safety) is not
    needed; the Foxglove sonar-cone scene is left out unless ``sonar_cones`` (it is three
    quarters of the logging cost; the readings themselves are in every ``/pioneer/cycle``).
    """
    from pioneer_bridge.logs.channels import obstacles_from_world
    from pioneer_bridge.logs.writer import RunLog
    from protocol.robots import robot_params

    if path.exists():
        path.unlink()  # a rerun into the same directory replaces its own outputs
    front = robot_params(world.robot.model).front_sonar_poses
    with RunLog(
        path,
        world_path=world.source,
        reference=reference.tolist(),
        obstacles=obstacles_from_world(world),
        robot_model=world.robot.model,
        sonar_poses=front if sonar_cones else (),
        metadata={"source": "pioneer-bridge bench (in-process)"},
        flush_interval_s=3600.0,
    ) as log:
        pending = list(detours)
        for rec in records:
            log.write_cycle(rec, _cycle_log_time_ns(rec.t_s))
            while pending and pending[0][0] <= rec.t_s:
                log.write_reference(pending.pop(0)[1].points(), _detour_log_time_ns(rec.t_s))
    return path


def _detour_log_time_ns(t_s: float) -> int:
    """Just after the log time of the cycle at ``t_s``: the cycles from the next on follow it."""
    return _cycle_log_time_ns(t_s) + 1


def write_plot(
    path: Path, world: World, reference: np.ndarray, records: list[CycleRecord], title: str,
    detours: Sequence[tuple[float, Trajectory]] = (),
) -> Path:
    """The paper-style figure of the run (``plot_run``), drawn from memory, not re-read."""
    from pioneer_bridge.logs.channels import obstacles_from_world
    from pioneer_bridge.logs.plot import RunData, plot_run
    from pioneer_bridge.logs.reader import PathChange

    cycles = tuple(records)
    data = RunData(
        source=str(path),
        cycles=cycles,
        reference=tuple((float(x), float(y), float(a)) for x, y, a in reference),
        obstacles=tuple(obstacles_from_world(world)),
        world_name=world.source.name,
        world_text=world.text,
        robot_model=world.robot.model,
        cycle_log_ns=tuple(_cycle_log_time_ns(c.t_s) for c in cycles) if detours else (),
        changes=tuple(PathChange(_detour_log_time_ns(t_s), tuple(
            (float(x), float(y), float(a)) for x, y, a in trajectory.points()))
            for t_s, trajectory in detours),
    )
    return plot_run(data, path, width_px=1200, height_px=600, title=title)
