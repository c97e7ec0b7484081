"""`pioneer-bridge run`: the daemon — connect to the robot, follow the path, log every cycle."""

from __future__ import annotations

import argparse
from pathlib import Path


def add_parser(subparsers: argparse._SubParsersAction[argparse.ArgumentParser]
               ) -> argparse.ArgumentParser:
    """Register the `run` verb."""
    parser = subparsers.add_parser(
        "run", help="run the daemon: connect, follow the path, log to MCAP",
        description="Connect to a Pioneer (serial, pty or TCP), run the dual fuzzy controller "
                    "once per status packet and record every cycle to an MCAP log. Flags "
                    "override the configuration file. Exit 2: bad configuration.")
    parser.add_argument("--config", type=Path, default=None, metavar="FILE",
                        help="configuration file (default /etc/pioneer-bridge/config.toml "
                             "if present)")
    parser.add_argument("--connect", metavar="URL", default=None,
                        help="serial:///dev/ttyUSB0?baud=9600, tcp://127.0.0.1:8101 or a "
                             "device path")
    source = parser.add_mutually_exclusive_group()
    source.add_argument("--world", type=Path, default=None, metavar="FILE",
                        help="world file: its [path], known obstacles and start pose")
    source.add_argument("--path", type=Path, default=None, metavar="FILE.csv",
                        help="reference path as CSV of x_mm,y_mm")
    parser.add_argument("--controller", default=None, metavar="paper|default|FILE",
                        help="controller configuration: paper, default (the default) or a file")
    parser.add_argument("--log-dir", type=Path, default=None, metavar="DIR",
                        help="where the MCAP log is written")
    parser.add_argument("--socket", type=Path, default=None, metavar="PATH",
                        help="control socket path (Unix socket, mode 0660)")
    parser.add_argument("--until-done", action="store_true",
                        help="exit 0 when the path is completed, 1 if the run ends otherwise")
    return parser


def run(args: argparse.Namespace) -> int:
    """Load the configuration (exit 2 on a bad one) and run the daemon until it ends."""
    from pioneer_bridge.daemon import main_from_args

    return main_from_args(args)
