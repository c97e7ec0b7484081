"""`pioneer-bridge demo`, the README's main command, end to end."""

from __future__ import annotations

import subprocess
from pathlib import Path

import pytest
from hil_helpers import bridge_command, circle_world

pytestmark = pytest.mark.hil


def test_demo_completes_and_writes_log_and_plot(tmp_path: Path) -> None:
    out = tmp_path / "out"
    result = subprocess.run(
        [*bridge_command(), "demo", "--world", str(circle_world(tmp_path)), "--speed", "10",
         "-o", str(out)], capture_output=True, text=True, timeout=120, check=False)
    assert result.returncode == 0, result.stdout + result.stderr
    text = result.stdout
    assert "completed:        yes" in text
    assert "contacts:         0" in text
    assert "tracking error:" in text and "avoidance rate:" in text
    mcaps = list(out.glob("*.mcap"))
    pngs = list(out.glob("*.png"))
    assert len(mcaps) == 1 and len(pngs) == 1
    assert pngs[0].read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
