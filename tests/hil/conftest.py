"""Fixtures of the hardware-in-the-loop tests (helpers live in hil_helpers.py)."""

from __future__ import annotations

import signal
import subprocess
import sys
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parent))  # for `import hil_helpers`

from hil_helpers import SPEED, DaemonProcess, SimProcess, start_sim  # noqa: E402


@pytest.fixture
def sim_factory(tmp_path: Path) -> Iterator[Any]:
    """Start emulators; every one is stopped at the end of the test."""
    started: list[SimProcess] = []

    def factory(world: Path, *, pty: bool = False, fault: str = "", speed: float = SPEED,
                truth: bool = True) -> tuple[SimProcess, Path]:
        truth_path = tmp_path / f"truth-{len(started)}.mcap"
        sim = start_sim(world, speed=speed, pty=pty, fault=fault,
                        truth_log=truth_path if truth else None,
                        stderr_path=tmp_path / f"sim-{len(started)}.stderr")
        started.append(sim)
        return sim, truth_path

    yield factory
    for sim in started:
        sim.stop()


@pytest.fixture
def daemons() -> Iterator[list[DaemonProcess]]:
    """Daemons started by a test; killed at the end if still running."""
    running: list[DaemonProcess] = []
    yield running
    for d in running:
        if d.proc.poll() is None:
            d.proc.send_signal(signal.SIGTERM)
            try:
                d.proc.wait(5)
            except subprocess.TimeoutExpired:
                d.kill()


