"""Cycle latency statistics: from a SIP's last byte arriving to the command bytes being written.

Samples are kept in a bounded window (the most recent ``window`` cycles) so the p50/p99 shown by
`ctl status` describe the robot now, not an hour ago; the whole-run count and maximum are kept
too. Pure: the caller measures the times and passes numbers in.
"""

from __future__ import annotations

import math
from collections import deque
from collections.abc import Iterable, Sequence
from dataclasses import dataclass


def percentile(sorted_values: Sequence[float], fraction: float) -> float:
    """The nearest-rank percentile (``fraction`` in [0, 1]) of already sorted values.

    Nearest rank (no interpolation) so p99 of 100 samples is the 99th smallest, a value that was
    actually observed. Raises ValueError on an empty sequence.
    """
    if not sorted_values:
        raise ValueError("percentile of no values")
    if not 0.0 <= fraction <= 1.0:
        raise ValueError(f"percentile fraction must be in [0, 1], got {fraction}")
    rank = max(1, math.ceil(fraction * len(sorted_values)))
    return sorted_values[rank - 1]


@dataclass(frozen=True, slots=True)
class LatencySummary:
    """p50/p99/max in milliseconds over the window, and the whole-run sample count."""

    count: int
    p50_ms: float | None
    p99_ms: float | None
    max_ms: float | None

    def as_dict(self) -> dict[str, float | int | None]:
        """JSON-ready form for the status reply and the log."""
        return {"count": self.count, "p50_ms": self.p50_ms, "p99_ms": self.p99_ms,
                "max_ms": self.max_ms}


class LatencyStats:
    """A bounded window of latency samples (seconds in, milliseconds out)."""

    def __init__(self, window: int = 10_000) -> None:
        if window < 1:
            raise ValueError(f"latency window must be >= 1, got {window}")
        self._samples: deque[float] = deque(maxlen=window)
        self._count = 0
        self._max_ms: float | None = None

    def add_s(self, latency_s: float) -> float:
        """Record one cycle's latency in seconds; returns it in milliseconds."""
        if latency_s < 0 or math.isnan(latency_s):
            raise ValueError(f"latency must be a non-negative number, got {latency_s}")
        ms = latency_s * 1000.0
        self._samples.append(ms)
        self._count += 1
        if self._max_ms is None or ms > self._max_ms:
            self._max_ms = ms
        return ms

    def extend_s(self, latencies_s: Iterable[float]) -> None:
        """Record many samples (seconds)."""
        for value in latencies_s:
            self.add_s(value)

    def summary(self) -> LatencySummary:
        """p50 and p99 over the window; None fields before the first sample."""
        if not self._samples:
            return LatencySummary(count=0, p50_ms=None, p99_ms=None, max_ms=None)
        ordered = sorted(self._samples)
        return LatencySummary(
            count=self._count,
            p50_ms=percentile(ordered, 0.50),
            p99_ms=percentile(ordered, 0.99),
            max_ms=self._max_ms,
        )
