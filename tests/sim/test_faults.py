"""The --fault spec parser and the seeded fault streams (pure, no processes)."""

from __future__ import annotations

import pytest

from sim.faults import FaultRandom, FaultSpec, FaultSpecError, parse_fault_spec

FULL = (
    "corrupt=0.01,drop-sip=0.05,delay-ms=30,disconnect-after=5,stall-after=8,already-open,"
    "reset-after=12,estop-after=3"
)


def test_the_issue_example_parses_to_every_field() -> None:
    spec = parse_fault_spec(FULL)
    assert spec == FaultSpec(
        corrupt=0.01,
        drop_sip=0.05,
        delay_ms=30.0,
        disconnect_after_s=5.0,
        stall_after_s=8.0,
        already_open=True,
        reset_after_s=12.0,
        estop_after_s=3.0,
    )
    assert spec.active


def test_empty_spec_is_no_faults_and_spaces_are_tolerated() -> None:
    assert parse_fault_spec("") == FaultSpec()
    assert not parse_fault_spec(" , ").active
    assert parse_fault_spec(" corrupt = 0.5 , already-open ") == FaultSpec(
        corrupt=0.5, already_open=True
    )


def test_describe_round_trips() -> None:
    spec = parse_fault_spec(FULL + ",estop-clear-after=2,stall-for=1.5")
    assert parse_fault_spec(spec.describe()) == spec
    assert FaultSpec().describe() == ""


def test_spec_is_frozen() -> None:
    spec = FaultSpec()
    with pytest.raises(AttributeError):
        spec.corrupt = 0.5  # type: ignore[misc]


@pytest.mark.parametrize(
    ("text", "needle"),
    [
        ("corupt=0.1", "unknown fault 'corupt'"),
        ("corrupt=1.5", "fraction in [0, 1]"),
        ("drop-sip=-0.1", "fraction in [0, 1]"),
        ("delay-ms=abc", "'abc' is not a number"),
        ("disconnect-after", "needs a value"),
        ("reset-after=", "needs a value"),
        ("stall-after=-1", "must be >= 0"),
        ("already-open=1", "takes no value"),
        ("corrupt=0.1,corrupt=0.2", "given twice"),
        ("estop-after=nan", "finite"),
        ("stall-for=2", "needs stall-after"),
        ("estop-clear-after=2", "needs estop-after"),
    ],
)
def test_bad_items_are_named(text: str, needle: str) -> None:
    with pytest.raises(FaultSpecError) as info:
        parse_fault_spec(text)
    message = str(info.value)
    assert needle in message
    assert isinstance(info.value, ValueError)


def test_error_quotes_the_offending_item_among_good_ones() -> None:
    with pytest.raises(FaultSpecError, match="'delay-ms=x'"):
        parse_fault_spec("corrupt=0.1,delay-ms=x,already-open")


def test_corruption_is_seeded_and_flips_about_the_fraction() -> None:
    data = bytes(range(256)) * 40  # 10240 bytes
    a = FaultRandom(7).corrupt(data, 0.05)
    b = FaultRandom(7).corrupt(data, 0.05)
    c = FaultRandom(8).corrupt(data, 0.05)
    assert a == b
    assert a != c
    changed = sum(x != y for x, y in zip(a, data, strict=True))
    assert 300 < changed < 750  # 512 expected; a changed byte is always different
    assert FaultRandom(7).corrupt(data, 0.0) == data


def test_drop_stream_is_independent_of_corruption_draws() -> None:
    r1 = FaultRandom(3)
    r2 = FaultRandom(3)
    r2.corrupt(b"x" * 100, 0.5)  # consuming the corruption stream ...
    drops1 = [r1.drop(0.3) for _ in range(200)]
    drops2 = [r2.drop(0.3) for _ in range(200)]
    assert drops1 == drops2  # ... does not shift the drop stream
    assert 30 < sum(drops1) < 90
    assert not any(FaultRandom(3).drop(0.0) for _ in range(50))
