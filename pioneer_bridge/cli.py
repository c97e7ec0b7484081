"""The `pioneer-bridge` command line: a thin dispatcher over one module per verb.

Each verb lives in `pioneer_bridge/commands/<verb>.py` and provides
`add_parser(subparsers) -> argparse.ArgumentParser` and `run(args) -> int`.
"""

from __future__ import annotations

import argparse
import importlib
import sys
from collections.abc import Sequence
from types import ModuleType

from pioneer_bridge import __version__

VERBS = ("run", "demo", "ctl", "doctor", "plot", "recover", "bench")


def _verb_modules() -> dict[str, ModuleType]:
    return {verb: importlib.import_module(f"pioneer_bridge.commands.{verb}") for verb in VERBS}


def build_parser(modules: dict[str, ModuleType]) -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="pioneer-bridge",
        description="Drive a Pioneer robot with the dual fuzzy controller, and study its logs.",
    )
    parser.add_argument("--version", action="version", version=f"pioneer-bridge {__version__}")
    subparsers = parser.add_subparsers(dest="verb", required=True, metavar="VERB")
    for module in modules.values():
        module.add_parser(subparsers)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    modules = _verb_modules()
    args = build_parser(modules).parse_args(argv)
    result: int = modules[args.verb].run(args)
    return result


if __name__ == "__main__":
    sys.exit(main())
