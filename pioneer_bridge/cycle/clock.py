"""The robot's clock, as the cycle sees it: robot time from the SIP stream.

The robot sends a SIP every 100 ms of its own time (docs/p2os.md §4.2, §7). The daemon's clock is
the host's; against the emulator at ``--speed K`` a host second is K robot seconds, and over a
lossy link some SIPs never arrive. Robot time is therefore counted in SIP periods:

- one period on the host's clock is estimated twice over the last ``window`` SIPs and the
  shorter estimate kept: the 35th percentile of the intervals between SIPs, leaving out those
  near zero (lost SIPs make some intervals two or three periods long; at the noisy link's
  loss of up to about 45 %, more than 35 % of the intervals are still one period), and the
  median time two SIPs take, halved (so SIPs the host delivers together, one read bringing
  two, one interval near zero and the next two periods long, do not move it either). "Near
  zero" is against the previous estimate, and two-SIP times near zero are left out too: after
  the daemon stalled, the SIPs queued meanwhile arrive in one burst, and a window full of
  them must not make robot time race: with fewer than ``warm_up`` intervals left in the
  window, the estimate holds;
- a stream that has slowed down is believed at once: when the last ``settle`` intervals are
  all at least 1.5 estimated periods long and agree with one another (within a quarter of
  their median), the arrivals before them are dropped and the period is estimated afresh.
  A burst that filled the warm-up (a robot or emulator sending SIPs it owed from before the
  session) would otherwise keep robot time racing for half a window. Lost SIPs do not look
  like this: they make intervals of one, two and three periods, not a run of equal long ones;
- robot time advances by each host interval times the rate that period gives, so a gap of lost
  SIPs counts as the time it lasted, and jitter in arrival times does not add up;
- until ``warm_up`` spans have been seen the rate is taken as 1 (the first SIPs of a session
  often arrive in a burst with the handshake's last bytes).

- a daemon that fell behind runs a cycle on the newest of the SIPs at hand only, and the
  SIPs it overtook are given with it (``received``). While such SIPs are in the window, the
  intervals between cycles say too little of the period (a host that keeps the daemon busy
  makes most of them longer than one period), so the period is also counted: the host time
  the window spans over the SIPs received in it, and the shorter estimate kept (SIPs lost on
  the link make the count's estimate long, never short).

`host_stall_s` is the longest the host has kept the daemon from its cycles over the last
``stall_memory_s`` (30 s) of robot time: the periods of the SIPs overtaken before one cycle.
All that time the last command stayed in force, and the next cycle could not change it; the
safety envelope holds each command that much longer. A host that stalled once stalls again
(over real bytes against an emulator at 20x on a 2-core machine, gaps of 0.3-1.5 s of robot
time came every few seconds), but not on a schedule, so the longest is kept, not a typical one.
On a real robot, with a cycle of a few ms in a 100 ms period, it stays 0.

`rate` (robot seconds per host second) turns a host-clock latency into robot time: the safety
envelope's horizons and the end-of-run rules run on robot time.

`sip_wait_s` is how long a command may stay in force before the next SIP lets the cycle change
it: each interval in the window counts as the number of periods it lasted (rounded, at least
the SIPs received in it), those periods less the SIPs received are the ones lost on the link
(overtaken SIPs were received: the host's delay is `host_stall_s`), and with that share ``p``
of SIPs lost, independently, the next SIP has arrived after ``k`` periods in all but ``p**k`` of
cases; ``k`` is the smallest with ``p**k <= risk``.
"""

from __future__ import annotations

import math
import statistics
from collections import deque

SIP_PERIOD_S = 0.1


def _quantile(values: list[float], q: float) -> float:
    ordered = sorted(values)
    return ordered[min(len(ordered) - 1, int(q * len(ordered)))]


class RobotClock:
    """Robot time from SIP arrival times on the host's clock."""

    def __init__(self, period_s: float = SIP_PERIOD_S, window: int = 61,
                 warm_up: int = 10, settle: int = 12, stall_memory_s: float = 30.0) -> None:
        self.period_s = period_s
        self.stall_memory_s = stall_memory_s
        self._stalls: deque[tuple[float, int]] = deque()  # (robot s, SIPs overtaken)
        self.warm_up = warm_up
        self.settle = max(settle, warm_up + 1)  # enough left to estimate from
        self.robot_s = 0.0
        self._arrivals: deque[float] = deque(maxlen=window + 2)
        self._received: deque[int] = deque(maxlen=window + 2)  # SIPs with each arrival
        self._period: float | None = None  # the last estimate (bursts are judged against it)

    @property
    def host_period_s(self) -> float | None:
        """One SIP period on the host's clock; None before the warm-up is over."""
        return self._period

    def _estimate(self) -> float | None:
        """The period from the arrivals in the window (module docstring)."""
        a = self._arrivals
        if len(a) < self.warm_up + 2:
            return None
        halves = [(a[i] - a[i - 2]) / 2.0 for i in range(2, len(a))]
        ref = self._period if self._period is not None else statistics.median(halves)
        halves = [h for h in halves if h >= 0.5 * ref]  # not two SIPs of one burst
        singles = [a[i] - a[i - 1] for i in range(1, len(a))]
        apart = [d for d in singles if d >= 0.5 * ref]  # not delivered together
        if min(len(halves), len(apart)) < self.warm_up:
            return self._period  # a window mostly of one burst says nothing new
        period = min(statistics.median(halves), _quantile(apart, 0.35))
        counted = self._counted_period()
        if counted is not None:
            period = min(period, counted)
        return period if period > 0.0 else self._period

    def _counted_period(self) -> float | None:
        """The window's host time over the SIPs received after its first arrival, when some
        of them were overtaken (module docstring); else None."""
        received = self._received
        later = sum(received) - received[0]
        if later <= len(received) - 1:  # one SIP per arrival: nothing was overtaken
            return None
        span = self._arrivals[-1] - self._arrivals[0]
        return span / later if span > 0.0 else None

    def _slowed_down(self) -> bool:
        """The last ``settle`` intervals are equal and well above the estimate (docstring)."""
        a, n = self._arrivals, self.settle
        if self._period is None or len(a) < n + 2:
            return False
        recent = [a[i] - a[i - 1] for i in range(len(a) - n, len(a))]
        typical = statistics.median(recent)
        return (min(recent) >= 1.5 * self._period
                and all(abs(d - typical) <= 0.25 * typical for d in recent))

    @property
    def missed_fraction(self) -> float:
        """The share of SIPs lost over the window (module docstring); 0 before the warm-up."""
        period, a = self._period, self._arrivals
        if period is None or len(a) < 2:
            return 0.0
        got = list(self._received)
        periods = [max(got[i], round((a[i] - a[i - 1]) / period)) for i in range(1, len(a))]
        total = sum(periods)
        return (total - sum(got[1:])) / total

    def sip_wait_s(self, risk: float = 0.05) -> float:
        """Robot seconds until the next SIP arrives, exceeded in at most ``risk`` of cases at
        the window's loss (module docstring): one period on a clean link."""
        p = self.missed_fraction
        if p <= risk:
            return self.period_s
        if p >= 1.0:
            return math.inf
        return math.ceil(math.log(risk) / math.log(p) - 1e-9) * self.period_s

    @property
    def host_stall_s(self) -> float:
        """The longest the host kept the daemon from a cycle lately, in robot seconds (module
        docstring); 0 when it has kept up."""
        return max((n for _t, n in self._stalls), default=0) * self.period_s

    @property
    def rate(self) -> float:
        """Robot seconds per host second (1 against a real robot; K against ``--speed K``);
        1 until the warm-up is over."""
        period = self.host_period_s
        return 1.0 if period is None else self.period_s / period

    def on_sip(self, host_s: float, received: int = 1) -> float:
        """A SIP arrived at ``host_s`` (with ``received - 1`` older ones it overtook): the
        robot time it stands for."""
        if received < 1:
            raise ValueError(f"received must be at least 1, not {received}")
        last = self._arrivals[-1] if self._arrivals else None
        rate = self.rate
        self._arrivals.append(host_s)
        self._received.append(received)
        if last is not None and host_s > last:
            self.robot_s += (host_s - last) * rate
        if received > 1 and last is not None:  # not the SIPs owed from before the session
            self._stalls.append((self.robot_s, received - 1))
        while self._stalls and self._stalls[0][0] < self.robot_s - self.stall_memory_s:
            self._stalls.popleft()
        if self._slowed_down():
            for _ in range(len(self._arrivals) - (self.settle + 1)):
                self._arrivals.popleft()
                self._received.popleft()
            self._period = None  # judge the new intervals by themselves
        self._period = self._estimate()
        return self.robot_s

    def restart(self) -> None:
        """A new session: the gap before it is not robot time the cycle saw (time goes on)."""
        self._arrivals.clear()
        self._received.clear()
        self._period = None
