"""`pioneer-bridge bench`: the navigation benchmark (paper and random suites, three controllers).

The verb is a thin parser over `pioneer_bridge.bench.cli`; the work is in that package.
"""

from __future__ import annotations

import argparse
from typing import Any


def add_parser(subparsers: Any) -> argparse.ArgumentParser:
    """Register the `bench` verb and its options."""
    parser: argparse.ArgumentParser = subparsers.add_parser(
        "bench",
        help="run the navigation benchmark (paper or random suite, several controllers)",
        description=(
            "Run the navigation benchmark: every scenario of a suite with every chosen controller, "
            "in-process (lockstep with the emulator's robot model) or --hil (daemon against "
            "pioneer-sim over TCP). Writes DIR/results.json, one MCAP log and one PNG per "
            "scenario and controller, and prints a table with one row per controller."
        ),
        epilog=(
            "Exit codes: 0 every run ran (the figures are reported, not judged); 2 bad arguments "
            "or a bad world file; 3 some run could not run (an internal error, not a controller "
            "failure): the runs are listed last and counted in the table's errors column only."
        ),
    )
    parser.add_argument(
        "--suite",
        choices=("paper", "random", "stress"),
        default=None,
        help="scenario suite (default: paper, unless --world is given); stress: the random "
        "generator with obstacles at bends, in narrowing passages and just off the path",
    )
    parser.add_argument("--n", type=int, default=20,
                        help="number of random or stress scenarios (default 20)")
    parser.add_argument("--seed", type=int, default=1, help="seed of the random suite (default 1)")
    parser.add_argument(
        "--world",
        action="append",
        default=[],
        metavar="FILE",
        nargs="+",
        help="world file(s) to run (the emulator's TOML format); may be repeated",
    )
    parser.add_argument(
        "--controllers",
        default="default,paper,pure-pursuit",
        help="comma-separated controllers, by the names `run --controller` takes, or controller "
        ".toml files (default: default,paper,pure-pursuit)",
    )
    parser.add_argument(
        "--faults",
        default="",
        metavar="SPEC",
        help="link faults in the emulator's --fault syntax, e.g. corrupt=0.01,drop-sip=0.05; "
        "in-process the link model reproduces drop-sip, corrupt and delay-ms, with --hil the "
        "emulator injects them",
    )
    parser.add_argument(
        "--latency-ms",
        default=None,
        metavar="Q",
        help="in-process: the command latency in robot ms, one value or the quantiles "
        "0,10,...,100 %% (default: as measured against pioneer-sim --speed 10)",
    )
    parser.add_argument(
        "--no-envelope",
        action="store_true",
        help="turn the safety envelope off (the paper-faithful figures; the daemon's default "
        "is on)",
    )
    parser.add_argument(
        "--envelope",
        default=None,
        metavar="FILE",
        help="a daemon configuration file (as run --config reads it) whose [envelope] and "
        "[detour] tables set the safety envelope and the detours for every run; keys it leaves "
        "out keep their defaults, its other tables are not used",
    )
    parser.add_argument(
        "--no-detours",
        action="store_true",
        help="a robot blocked on its path is never sent round (the daemon's [detour] enabled = "
        "false; its default is on)",
    )
    parser.add_argument(
        "--hil",
        action="store_true",
        help="hardware in the loop: run pioneer-sim and pioneer-bridge run over TCP",
    )
    parser.add_argument(
        "--speed", type=float, default=20.0, help="--hil only: emulator time scale (default 20)"
    )
    parser.add_argument("--out", default="bench-out", metavar="DIR", help="output directory")
    parser.add_argument(
        "--jobs", type=int, default=0, help="worker processes (default: one per core)"
    )
    parser.add_argument(
        "--cluster",
        default=None,
        metavar="tcp://HOST:PORT",
        help="run the same batches on a Dask scheduler started with `dask scheduler` "
        "(needs pip install 'pioneer-bridge[cluster]'); logs and figures come back to --out",
    )
    parser.add_argument(
        "--batch",
        type=int,
        default=16,
        help="runs stepped in lockstep per worker, sharing one batched fuzzy evaluation (16)",
    )
    parser.add_argument(
        "--plots",
        choices=("all", "failures", "none"),
        default="all",
        help="which runs get a PNG figure (default all)",
    )
    parser.add_argument("--no-logs", action="store_true", help="do not write the MCAP logs")
    parser.add_argument(
        "--sonar-cones",
        action="store_true",
        help="also log the Foxglove sonar-cone scene (about 4x the logging cost)",
    )
    parser.add_argument(
        "--perf", action="store_true", help="print the performance table instead of a suite run"
    )
    return parser


def run(args: argparse.Namespace) -> int:
    """Run the benchmark as the parsed arguments say; return the exit code."""
    from pioneer_bridge.bench.cli import main

    return main(args)
