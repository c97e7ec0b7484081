"""The TOML writer: what it writes reads back with tomllib as the same value."""

from __future__ import annotations

import math
import tomllib

import pytest

from pioneer_bridge.tomltext import toml_key, toml_value


@pytest.mark.parametrize("value", [True, False, 0, -3, 2.5, 1e-9, "a \"quoted\" \\ name",
                                   [1.0, [2, 3]], (4.0, 5.0), []])
def test_a_value_reads_back_as_itself(value: object) -> None:
    read = tomllib.loads(f"k = {toml_value(value)}")["k"]
    want = list(value) if isinstance(value, tuple) else value
    assert read == want and type(read) is type(want)


def test_non_finite_numbers_are_tomls_inf_and_nan() -> None:
    doc = tomllib.loads(f"a = {toml_value(math.inf)}\nb = {toml_value(-math.inf)}\n"
                        f"c = {toml_value(math.nan)}")
    assert doc["a"] == math.inf and doc["b"] == -math.inf and math.isnan(doc["c"])


def test_keys_are_bare_when_they_can_be_and_quoted_otherwise() -> None:
    assert toml_key("v_mm_s") == "v_mm_s"
    assert toml_key("a.b c") == '"a.b c"'
    assert tomllib.loads(f"{toml_key('a.b c')} = 1") == {"a.b c": 1}


def test_anything_else_is_refused_by_type() -> None:
    with pytest.raises(TypeError, match="cannot write dict to TOML"):
        toml_value({"x": 1})
