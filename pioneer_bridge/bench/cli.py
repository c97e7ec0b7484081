"""`pioneer-bridge bench`: choose the scenarios, run them, write results.json, print the table.

Exit codes: 0 every run ran (goals met or not: the benchmark reports, it does not judge),
2 bad arguments or a bad world file, 3 some run could not run (an internal error such as a
reference the trajectory refuses, not a controller failure): each is printed with its error,
the table counts it in its errors column only, and the list of them is printed last.
"""

from __future__ import annotations

import argparse
import dataclasses
import sys
import time
from collections import Counter
from pathlib import Path

from pioneer_bridge.bench.controllers import parse_controllers
from pioneer_bridge.bench.jobs import Job, JobResult
from pioneer_bridge.bench.linkmodel import LinkModel, parse_latency
from pioneer_bridge.bench.pool import Progress, default_workers, run_jobs
from pioneer_bridge.bench.report import (
    envelope_lines,
    format_table,
    shortfalls,
    slip_line,
    summarize,
    write_details,
    write_results,
)
from pioneer_bridge.bench.suites import (
    Scenario,
    paper_suite,
    random_suite,
    stress_suite,
    user_suite,
)
from pioneer_bridge.config import load_config
from pioneer_bridge.cycle.blocked import DetourRules
from pioneer_bridge.envelope import EnvelopeConfig, non_default


def _worlds(args: argparse.Namespace) -> list[str]:
    out: list[str] = []
    for group in args.world or []:
        out.extend(group if isinstance(group, list) else [group])
    return out


def choose_scenarios(args: argparse.Namespace, out_dir: Path) -> list[Scenario]:
    """The suite the arguments name (paper by default), plus any --world files."""
    worlds = _worlds(args)
    suite = args.suite or (None if worlds else "paper")
    scenarios: list[Scenario] = []
    if suite == "paper":
        scenarios += paper_suite()
    elif suite in ("random", "stress"):
        if args.n < 1:
            raise ValueError(f"--n must be at least 1, got {args.n}")
        make = random_suite if suite == "random" else stress_suite
        scenarios += make(args.seed, args.n, out_dir)
    scenarios += user_suite(worlds)
    # Output files are named after scenarios: make every name unique.
    seen: set[str] = set()
    unique: list[Scenario] = []
    for sc in scenarios:
        name, k = sc.name, 2
        while name in seen:
            name, k = f"{sc.name}-{k}", k + 1
        seen.add(name)
        unique.append(Scenario(name, sc.world_path))
    return unique


def link_model(args: argparse.Namespace) -> LinkModel:
    """The in-process link: --latency-ms and --faults on the measured default (ValueError)."""
    link = LinkModel()
    if args.latency_ms is not None:
        link = dataclasses.replace(link, latency_ms=parse_latency(args.latency_ms))
    if args.faults and not args.hil:
        link = link.with_faults(args.faults)
    return link


def envelope_config(args: argparse.Namespace) -> EnvelopeConfig:
    """The envelope every run uses: the daemon's defaults, off with ``--no-envelope``, or the
    ``[envelope]`` table of the daemon configuration file ``--envelope`` names (read and checked
    as the daemon reads it, `load_config`; its other tables are not used)."""
    path = getattr(args, "envelope", None)
    if path is None:
        return EnvelopeConfig(enabled=not args.no_envelope)
    if args.no_envelope:
        raise ValueError("--envelope and --no-envelope: give one of them")
    return load_config(Path(path), explicit=True).envelope


def detour_rules(args: argparse.Namespace) -> DetourRules:
    """The detour rules every run uses: the daemon's defaults, or the ``[detour]`` table of the
    file ``--envelope`` names; ``--no-detours`` turns them off either way."""
    path = getattr(args, "envelope", None)
    rules = DetourRules() if path is None else load_config(Path(path), explicit=True).detour
    if getattr(args, "no_detours", False):
        rules = dataclasses.replace(rules, enabled=False)
    return rules


def main(args: argparse.Namespace) -> int:
    """Run the benchmark (see the module docstring for exit codes)."""
    out_dir = Path(args.out)
    if args.perf:
        from pioneer_bridge.bench.perf import run_perf

        code: int = run_perf(out_dir)
        return code
    try:
        controllers = parse_controllers(args.controllers)
        link = link_model(args)
        envelope = envelope_config(args)
        detour = detour_rules(args)
        out_dir.mkdir(parents=True, exist_ok=True)
        scenarios = choose_scenarios(args, out_dir)
    except (ValueError, FileNotFoundError) as exc:
        print(f"pioneer-bridge bench: {exc}", file=sys.stderr)
        return 2
    if args.hil and getattr(args, "cluster", None):
        print("pioneer-bridge bench: --cluster runs in-process jobs; it cannot be used with --hil",
              file=sys.stderr)
        return 2
    t0 = time.perf_counter()
    if args.hil:
        from pioneer_bridge.bench.hil import run_hil

        results = run_hil(scenarios, controllers, out_dir, speed=args.speed, plot=args.plots,
                          fault=args.faults, envelope=envelope, detour=detour)
    else:
        jobs = [
            Job(
                index=i * len(controllers) + j,
                scenario=sc.name,
                world_path=str(sc.world_path),
                controller=name,
                out_dir=str(out_dir),
                write_log=not args.no_logs,
                plot=args.plots,
                sonar_cones=args.sonar_cones,
                link=link,
                envelope=envelope,
                detour=detour,
            )
            for i, sc in enumerate(scenarios)
            for j, name in enumerate(controllers)
        ]
        workers = args.jobs or default_workers()
        progress = Progress(len(jobs)) if len(jobs) > 1 else None
        cluster = getattr(args, "cluster", None)
        try:
            results = run_jobs(jobs, workers, progress, batch_size=args.batch, cluster=cluster)
        except ConnectionError as exc:  # cluster.ClusterError: no extra, no scheduler, no worker
            print(f"pioneer-bridge bench: {exc}", file=sys.stderr)
            return 2
    wall = time.perf_counter() - t0
    changed = non_default(envelope)
    if changed:
        print("envelope settings: " + ", ".join(f"{k} = {v}" for k, v in changed.items()))
    if changed_detour := non_default(detour):
        print("detour settings: " + ", ".join(f"{k} = {v}" for k, v in changed_detour.items()))
    return report(results, out_dir, wall, args)


EXIT_ERRORS = 3


def report(results: list[JobResult], out_dir: Path, wall_s: float, args: argparse.Namespace) -> int:
    """Write results.json, print the table, the runs missing the goals and the runs that could
    not run; the exit code (module docstring)."""
    rows = [r.row for r in results]
    path = write_results(out_dir / "results.json", rows)
    errors: dict[str, int] = {}
    for r in results:
        if r.error:
            errors[r.row["controller"]] = errors.get(r.row["controller"], 0) + 1
            print(f"error: {r.row['scenario']} / {r.row['controller']}: {r.error}", file=sys.stderr)
    write_details(out_dir / "details.json", results)
    accel: dict[str, list[float]] = {}
    for r in results:
        if r.metrics is not None:
            accel.setdefault(r.row["controller"], []).append(r.metrics.mean_abs_accel_mm_s2)
    mean_accel = {k: sum(v) / len(v) for k, v in accel.items() if v}
    print(format_table(summarize(rows, errors, mean_accel)))
    print()
    print("\n".join(envelope_lines(results)))
    mode = "hil" if args.hil else "in-process"
    cycles = sum(r.cycles for r in results)
    print(f"\n{len(results)} runs ({mode}), {cycles} cycles, wall {wall_s:.1f} s; results: {path}")
    slipped = slip_line(results)
    if slipped:
        print(slipped)
    for name in dict.fromkeys(r.row["controller"] for r in results):
        if name == "pure-pursuit":
            continue  # the baseline stops at obstacles by design; its misses are expected
        misses = []
        by_goal: Counter[str] = Counter()
        for r in results:
            if r.row["controller"] != name or r.error:
                continue
            why = shortfalls(r.row, r.metrics.rejoined if r.metrics else True)
            by_goal.update(why.keys())
            if why:
                misses.append(f"  {r.row['scenario']}: {', '.join(why.values())} "
                              f"[{r.end_reason}]")
        if misses:
            tally = ", ".join(f"{goal} {n}" for goal, n in by_goal.items())
            print(f"\n{name}: {len(misses)} run(s) miss the goals ({tally}):")
            print("\n".join(misses[:40]))
            if len(misses) > 40:
                print(f"  ... and {len(misses) - 40} more (see results.json)")
    failed = [r for r in results if r.error]
    if not failed:
        return 0
    print(
        f"\n{len(failed)} run(s) could not run (internal errors, not controller failures; "
        f"details.json has each error):",
        file=sys.stderr,
    )
    for r in failed:
        print(f"  {r.row['scenario']} / {r.row['controller']}", file=sys.stderr)
    return EXIT_ERRORS
