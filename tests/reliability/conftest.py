"""Fixtures of the reliability tests (helpers live in reliability_helpers.py)."""

from __future__ import annotations

import sys
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parent))  # for `import reliability_helpers`


@pytest.fixture
def cleanup() -> Iterator[list[Any]]:
    """Processes (Sim / Daemon) a test started; each is stopped at the end of the test."""
    started: list[Any] = []
    yield started
    for proc in reversed(started):
        proc.stop()
