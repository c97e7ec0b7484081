"""`pioneer-bridge plot LOG.mcap -o FIG.png`: draw a run like the paper's figures 14 to 18."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Any


def add_parser(subparsers: Any) -> argparse.ArgumentParser:
    """Register the `plot` verb and its options."""
    parser: argparse.ArgumentParser = subparsers.add_parser(
        "plot",
        help="plot a run log: reference vs driven path, obstacles, error and speed over time",
        description=(
            "Draw a run log into a PNG: the reference and the driven path with avoidance "
            "stretches marked, obstacles (known grey, unforeseen red), faint sonar hits, and a "
            "second panel of cross-track error and speed over time. A log without a footer "
            "(from a crash) is recovered in memory first."
        ),
    )
    parser.add_argument("log", metavar="LOG.mcap", help="the run log to plot")
    parser.add_argument(
        "-o", "--output", metavar="FIG.png", default=None, help="output PNG (default: LOG.png)"
    )
    parser.add_argument("--width", type=int, default=1600, help="width in pixels (default 1600)")
    parser.add_argument("--height", type=int, default=800, help="height in pixels (default 800)")
    parser.add_argument("--title", default=None, help="title of the path panel")
    return parser


def run(args: argparse.Namespace) -> int:
    """Plot the log; exit 2 with a one-line reason when it cannot be read."""
    from pioneer_bridge.plot import plot_run

    log = Path(args.log)
    out = Path(args.output) if args.output else log.with_suffix(".png")
    try:
        plot_run(log, out, width_px=args.width, height_px=args.height, title=args.title)
    except ValueError as exc:
        print(f"pioneer-bridge plot: {exc}", file=sys.stderr)
        return 2
    print(f"wrote {out}")
    return 0
