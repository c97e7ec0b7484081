"""The reconnect backoff policy: pure numbers in, delays out."""

import pytest

from pioneer_bridge.backoff import Backoff, BackoffPolicy


def test_delays_double_up_to_the_cap() -> None:
    policy = BackoffPolicy(initial_s=0.1, factor=2.0, max_s=1.0)
    assert [policy.delay_s(n) for n in range(7)] == pytest.approx(
        [0.0, 0.1, 0.2, 0.4, 0.8, 1.0, 1.0])


def test_a_very_long_outage_stays_at_the_cap() -> None:
    assert BackoffPolicy(initial_s=0.1, max_s=3.0).delay_s(10_000) == pytest.approx(3.0)


def test_jitter_spreads_symmetrically_around_the_base() -> None:
    policy = BackoffPolicy(initial_s=1.0, factor=2.0, max_s=10.0, jitter=0.25)
    assert policy.delay_s(2, unit_random=0.0) == pytest.approx(1.5)
    assert policy.delay_s(2, unit_random=0.5) == pytest.approx(2.0)
    assert policy.delay_s(2, unit_random=0.999999) == pytest.approx(2.5, rel=1e-5)


def test_max_attempts_gives_up() -> None:
    policy = BackoffPolicy(initial_s=0.1, max_attempts=3)
    assert policy.delay_s(2) is not None
    assert policy.delay_s(3) is None


@pytest.mark.parametrize(
    ("kwargs", "word"),
    [({"initial_s": 0}, "initial_s"), ({"factor": 0.5}, "factor"),
     ({"initial_s": 2, "max_s": 1}, "max_s"), ({"jitter": 1.0}, "jitter"),
     ({"max_attempts": 0}, "max_attempts")],
)
def test_bad_parameters_are_named(kwargs: dict[str, float], word: str) -> None:
    with pytest.raises(ValueError, match=word):
        BackoffPolicy(**kwargs)  # type: ignore[arg-type]


def test_negative_failures_rejected() -> None:
    with pytest.raises(ValueError, match="failures"):
        BackoffPolicy().delay_s(-1)


def test_counter_grows_and_a_healthy_session_resets_it() -> None:
    backoff = Backoff(BackoffPolicy(initial_s=0.5, factor=2.0, max_s=8.0), reset_after_s=10.0)
    assert backoff.next_delay_s() == pytest.approx(0.5)
    assert backoff.next_delay_s() == pytest.approx(1.0)
    backoff.session_ended(3.0)  # short session: keep backing off
    assert backoff.next_delay_s() == pytest.approx(2.0)
    backoff.session_ended(30.0)
    assert backoff.failures == 0
    assert backoff.next_delay_s() == pytest.approx(0.5)
