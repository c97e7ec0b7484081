"""The envelope is a pure core: no I/O, no clock, no asyncio, and it needs nothing of the daemon."""

from __future__ import annotations

import ast
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
PACKAGE = ROOT / "pioneer_bridge" / "envelope"
SHARED_GEOMETRY = "sim.geometry"
FORBIDDEN = {"asyncio", "socket", "serial", "time", "logging", "threading", "os", "pathlib",
             "datetime", "random"}


def _imports(path: Path) -> set[str]:
    names: set[str] = set()
    for node in ast.walk(ast.parse(path.read_text(), filename=str(path))):
        if isinstance(node, ast.Import):
            names.update(alias.name for alias in node.names)
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            names.add(node.module)
    return names


def test_the_envelope_imports_no_io_and_no_clock() -> None:
    files = sorted(PACKAGE.glob("*.py"))
    assert len(files) >= 6
    for path in files:
        for name in _imports(path):
            root = name.split(".")[0]
            assert root not in FORBIDDEN, f"{path.name} imports {name}"
            assert (root in sys.stdlib_module_names or root in ("numpy", "protocol")
                    or name.startswith("pioneer_bridge.envelope")
                    or name == SHARED_GEOMETRY), f"{path.name} imports {name}"


def test_the_shared_geometry_the_known_map_casts_with_is_pure_too() -> None:
    # knownmap.py casts sonar rays with the world model's geometry (one definition of a shape
    # and of a ray hitting it, as the emulator's sonar uses).
    path = ROOT / "sim" / "geometry.py"
    for name in _imports(path):
        root = name.split(".")[0]
        assert root not in FORBIDDEN, f"{path.name} imports {name}"
        assert root in sys.stdlib_module_names or root == "numpy", f"{path.name} imports {name}"
