"""Fixtures of the log tests."""

from __future__ import annotations

from pathlib import Path

import pytest

from .logbuilders import WORLD_TOML


@pytest.fixture
def world_file(tmp_path: Path) -> Path:
    """A small world file to attach."""
    path = tmp_path / "world.toml"
    path.write_text(WORLD_TOML)
    return path
