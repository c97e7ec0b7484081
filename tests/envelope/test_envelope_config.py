"""EnvelopeConfig and the [envelope] table: defaults, and errors that name the key."""

from __future__ import annotations

import math
import tomllib
from typing import Any

import pytest

from pioneer_bridge.config import Limits
from pioneer_bridge.envelope import EnvelopeConfig, non_default, parse_envelope


def test_the_decelerations_default_to_the_daemons_limits() -> None:
    cfg, limits = EnvelopeConfig(), Limits()
    assert cfg.decel_mm_s2 == limits.decel_mm_s2
    assert cfg.rot_decel_deg_s2 == limits.rot_decel_deg_s2
    assert cfg.margin_mm == 100.0 and cfg.enabled


def test_a_toml_table_round_trips() -> None:
    table = tomllib.loads("""
        enabled = false
        margin_mm = 150
        memory_s = 4.5
        memory_points = 200
    """)
    cfg = parse_envelope(table, "robot.toml")
    assert cfg == EnvelopeConfig(enabled=False, margin_mm=150.0, memory_s=4.5, memory_points=200)
    assert isinstance(cfg.margin_mm, float)
    assert parse_envelope({}, "robot.toml") == EnvelopeConfig()


def test_non_default_is_the_table_parse_envelope_reads_back() -> None:
    cfg = EnvelopeConfig(enabled=False, margin_mm=112.5, memory_points=300, carve_mm=25.0)
    table = non_default(cfg)
    assert table == {"enabled": False, "margin_mm": 112.5, "memory_points": 300,
                     "carve_mm": 25.0}
    assert parse_envelope(table, "x.toml") == cfg
    assert non_default(EnvelopeConfig()) == {}  # the defaults: no key


@pytest.mark.parametrize(("key", "value", "problem"), [
    ("margin_mm", -1, "must be >= 0, got -1"),
    ("range_error_mm", -5, "must be >= 0, got -5"),
    ("memory_s", 0, "must be > 0, got 0"),
    ("memory_points", 2.5, "expected an integer, got 2.5"),
    ("memory_points", 0, "must be >= 1, got 0"),
    ("decel_mm_s2", "fast", "expected a number, got 'fast'"),
    ("hold_s", math.inf, "must be finite, got inf"),
    ("clear_cone_deg", 200, "must be <= 180, got 200"),
    ("enabled", 1, "expected true or false, got 1"),
    ("margin_mm", True, "expected a number, got True"),
    ("beam_deg", -5, "must be >= 0, got -5"),
    ("arc_step_mm", 0, "must be > 0, got 0"),
    ("arc_points", 0, "must be >= 1, got 0"),
    ("backoff_after", 1.5, "expected an integer, got 1.5"),
    ("backoff_mm", -1, "must be > 0, got -1"),
    ("backoff_mm_s", 0, "must be > 0, got 0"),
])
def test_a_bad_value_names_where_the_key_and_the_problem(key: str, value: Any,
                                                         problem: str) -> None:
    with pytest.raises(ValueError) as err:
        parse_envelope({key: value}, "robot.toml")
    assert str(err.value) == f"robot.toml: [envelope] {key}: {problem}"
    with pytest.raises(ValueError) as err:
        EnvelopeConfig(**{key: value})
    assert str(err.value) == f"EnvelopeConfig.{key}: {problem}"


def test_an_unknown_key_is_refused_with_the_known_ones() -> None:
    with pytest.raises(ValueError, match=r"^robot.toml: \[envelope\] margin: unknown key "
                                         r"\(known: arc_points, arc_step_mm, .*margin_mm"):
        parse_envelope({"margin": 100}, "robot.toml")
