"""Cycle latency statistics (numbers in, no clocks)."""

import pytest

from pioneer_bridge.latency import LatencyStats, percentile


def test_nearest_rank_percentiles() -> None:
    values = [float(v) for v in range(1, 101)]
    assert percentile(values, 0.5) == 50.0
    assert percentile(values, 0.99) == 99.0
    assert percentile(values, 1.0) == 100.0
    assert percentile([7.0], 0.99) == 7.0


def test_percentile_rejects_empty_and_bad_fraction() -> None:
    with pytest.raises(ValueError, match="no values"):
        percentile([], 0.5)
    with pytest.raises(ValueError, match="fraction"):
        percentile([1.0], 1.5)


def test_summary_in_milliseconds() -> None:
    stats = LatencyStats()
    assert stats.summary().p99_ms is None
    stats.extend_s([0.001] * 98 + [0.010, 0.020])
    summary = stats.summary()
    assert summary.count == 100
    assert summary.p50_ms == pytest.approx(1.0)
    assert summary.p99_ms == pytest.approx(10.0)
    assert summary.max_ms == pytest.approx(20.0)
    assert summary.as_dict()["p99_ms"] == pytest.approx(10.0)


def test_window_forgets_old_samples_but_counts_them() -> None:
    stats = LatencyStats(window=10)
    stats.extend_s([1.0] * 10 + [0.001] * 10)
    summary = stats.summary()
    assert summary.count == 20
    assert summary.p99_ms == pytest.approx(1.0)
    assert summary.max_ms == pytest.approx(1000.0)


def test_negative_latency_rejected() -> None:
    with pytest.raises(ValueError, match="non-negative"):
        LatencyStats().add_s(-0.001)
