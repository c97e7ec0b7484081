"""`pioneer-bridge doctor`: find out why the robot link does not work, with a fix per finding."""

from __future__ import annotations

import argparse
from pathlib import Path


def add_parser(subparsers: argparse._SubParsersAction[argparse.ArgumentParser]
               ) -> argparse.ArgumentParser:
    """Register the `doctor` verb."""
    parser = subparsers.add_parser(
        "doctor", help="check the robot's port, permissions and handshake",
        description="Check that the configured port exists and can be opened, that brltty or "
                    "ModemManager is not holding it, then try the handshake at each baud rate "
                    "and report the robot's name, class, subclass and firmware. Every finding "
                    "comes with a one-line fix. Exit 0 when a robot answered.")
    parser.add_argument("--connect", metavar="URL", default=None,
                        help="link URL (default: from the configuration file)")
    parser.add_argument("--config", type=Path, default=None, metavar="FILE",
                        help="configuration file (default /etc/pioneer-bridge/config.toml)")
    return parser


def run(args: argparse.Namespace) -> int:
    """Run the checks and print the findings."""
    from pioneer_bridge.doctor import doctor_main

    return doctor_main(args)
