"""Reconnect delays: a pure exponential backoff policy with optional jitter.

The daemon asks the policy how long to wait before the next connection attempt; the policy never
sleeps or reads a clock. A successful session that lasted long enough resets it, so a robot that
drops the link once an hour reconnects at once, while a cable that flaps every second is retried
ever more slowly up to the cap.
"""

from __future__ import annotations

import random
from dataclasses import dataclass, field


@dataclass(frozen=True, slots=True)
class BackoffPolicy:
    """Exponential backoff: ``initial_s * factor**n`` capped at ``max_s``, ±``jitter`` fraction.

    ``max_attempts`` of ``None`` retries forever; otherwise ``delay_s`` returns ``None`` once the
    number of consecutive failures reaches it (the caller gives up).
    """

    initial_s: float = 0.1
    factor: float = 2.0
    max_s: float = 5.0
    jitter: float = 0.0
    max_attempts: int | None = None

    def __post_init__(self) -> None:
        if not self.initial_s > 0:
            raise ValueError(f"backoff initial_s must be > 0, got {self.initial_s}")
        if not self.factor >= 1:
            raise ValueError(f"backoff factor must be >= 1, got {self.factor}")
        if not self.max_s >= self.initial_s:
            raise ValueError(
                f"backoff max_s ({self.max_s}) must be >= initial_s ({self.initial_s})")
        if not 0 <= self.jitter < 1:
            raise ValueError(f"backoff jitter must be in [0, 1), got {self.jitter}")
        if self.max_attempts is not None and self.max_attempts < 1:
            raise ValueError(f"backoff max_attempts must be >= 1, got {self.max_attempts}")

    def delay_s(self, failures: int, unit_random: float = 0.5) -> float | None:
        """The wait before the attempt that follows ``failures`` consecutive failures.

        ``unit_random`` in [0, 1) drives the jitter (0.5 means none), so tests pass numbers.
        Returns ``None`` when ``max_attempts`` failures have been reached.
        """
        if failures < 0:
            raise ValueError(f"failures must be >= 0, got {failures}")
        if self.max_attempts is not None and failures >= self.max_attempts:
            return None
        if failures == 0:
            return 0.0
        # Cap the exponent first so a long outage cannot overflow a float.
        exponent = min(failures - 1, 64)
        base = min(self.initial_s * self.factor**exponent, self.max_s)
        return base * (1.0 + self.jitter * (2.0 * unit_random - 1.0))


@dataclass(slots=True)
class Backoff:
    """The mutable counter that goes with a `BackoffPolicy` (one per link).

    ``reset_after_s``: a session that stayed up at least this long resets the failure count.
    """

    policy: BackoffPolicy
    reset_after_s: float = 10.0
    failures: int = 0
    _rng: random.Random = field(default_factory=random.Random, repr=False)

    def next_delay_s(self) -> float | None:
        """Record one more failure and return the wait before the next attempt (None: give up)."""
        self.failures += 1
        return self.policy.delay_s(self.failures, self._rng.random())

    def session_ended(self, session_duration_s: float) -> None:
        """Forget earlier failures if the session that just ended was a healthy one."""
        if session_duration_s >= self.reset_after_s:
            self.failures = 0
