"""`pioneer-bridge demo`: the emulator on a built-in world, the daemon against it, a summary."""

from __future__ import annotations

import argparse
from pathlib import Path


def add_parser(subparsers: argparse._SubParsersAction[argparse.ArgumentParser]
               ) -> argparse.ArgumentParser:
    """Register the `demo` verb."""
    parser = subparsers.add_parser(
        "demo", help="drive the emulated robot around a circle with unforeseen obstacles",
        description="Start `pioneer-sim` on a built-in world (a circular path with unforeseen "
                    "obstacles, like the paper's figure 15) over TCP at a fast time scale, run "
                    "the daemon against it until the path is done, print a summary and write "
                    "the MCAP log and a PNG plot to the output directory.")
    parser.add_argument("--world", type=Path, default=None, metavar="FILE",
                        help="world file (default: the built-in circle_obstacles world)")
    parser.add_argument("--speed", type=float, default=10.0,
                        help="emulator time scale (default 10x real time)")
    parser.add_argument("--controller", default="default", metavar="paper|default|FILE",
                        help="controller configuration (default: default, the tuned values)")
    parser.add_argument("--output-dir", "-o", type=Path, default=Path("."), metavar="DIR",
                        help="where the MCAP log and the PNG go (default: current directory)")
    parser.add_argument("--timeout", type=float, default=120.0, metavar="S",
                        help="give up after this many wall-clock seconds (default 120)")
    return parser


def run(args: argparse.Namespace) -> int:
    """Run the demo; 0 when the path was completed."""
    from pioneer_bridge.demo import run_demo

    return run_demo(world=args.world, speed=args.speed, controller=args.controller,
                    output_dir=args.output_dir, timeout_s=args.timeout)
