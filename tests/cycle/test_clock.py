"""Robot time from SIP arrivals, with numbers for the host's clock."""

import numpy as np
import pytest

from pioneer_bridge.cycle.clock import RobotClock


def _feed(clock: RobotClock, times: list[float]) -> None:
    for t in times:
        clock.on_sip(t)


def test_a_real_robot_runs_at_the_hosts_rate() -> None:
    clock = RobotClock()
    _feed(clock, [k * 0.1 + (0.003 if k % 3 else 0.0) for k in range(50)])
    assert clock.robot_s == pytest.approx(4.9, rel=0.05)
    assert clock.rate == pytest.approx(1.0, rel=0.05)


def test_an_emulator_at_ten_times_runs_ten_times_once_warmed_up() -> None:
    clock = RobotClock()
    _feed(clock, [k * 0.01 for k in range(20)])
    before = clock.robot_s
    _feed(clock, [k * 0.01 for k in range(20, 120)])
    assert clock.rate == pytest.approx(10.0)
    assert clock.robot_s - before == pytest.approx(10.0, rel=0.01)


def test_sips_delivered_together_do_not_change_the_rate() -> None:
    clock = RobotClock()
    # 10x, but the host reads two SIPs at a time: 50 us apart, a pair every 20 ms
    _feed(clock, [(k // 2) * 0.02 + (k % 2) * 0.00005 for k in range(40)])
    before = clock.robot_s
    _feed(clock, [(k // 2) * 0.02 + (k % 2) * 0.00005 for k in range(40, 240)])
    assert clock.rate == pytest.approx(10.0, rel=0.02)
    assert clock.robot_s - before == pytest.approx(20.0, rel=0.02)


def test_a_burst_at_the_start_of_a_session_does_not_make_time_jump() -> None:
    clock = RobotClock()
    _feed(clock, [k * 0.00005 for k in range(3)])  # the handshake's tail, 50 us apart
    _feed(clock, [0.0001 + k * 0.01 for k in range(1, 100)])  # then 10x
    assert clock.rate == pytest.approx(10.0)
    assert 9.0 <= clock.robot_s <= 10.0  # behind by at most the warm-up (rate 1 meanwhile)


def test_a_burst_that_fills_the_warm_up_is_forgotten_once_the_stream_slows() -> None:
    # 30 SIPs owed from before the session arrive 1.5 ms apart, then the stream runs at 10x:
    # the first estimate says 67x; robot time must not keep racing for half a window.
    clock, t = RobotClock(), 0.0
    for _ in range(30):
        clock.on_sip(t)
        t += 0.0015
    assert clock.rate > 50.0  # nothing yet tells the burst from a fast robot
    before = clock.robot_s
    for _ in range(50):
        t += 0.01
        clock.on_sip(t)
    assert clock.rate == pytest.approx(10.0)
    # 50 SIPs are 5 s of robot time; the 12 it takes to see the slower stream count too fast
    assert 5.0 <= clock.robot_s - before <= 5.0 + 12 * 0.01 * 67


@pytest.mark.parametrize("loss", [0.05, 0.33, 0.45])  # 0.45: the stress suite's noisy link
def test_lost_sips_count_as_the_time_they_took(loss: float) -> None:
    rng = np.random.default_rng(3)
    clock = RobotClock()
    arrived = [k for k in range(600) if k < 12 or rng.random() > loss]
    _feed(clock, [k * 0.1 + rng.uniform(0.0, 0.02) for k in arrived])
    # jitter of a fifth of a period makes the rate read a few percent high, never low
    assert clock.rate == pytest.approx(1.0, abs=0.1)
    assert clock.robot_s == pytest.approx(arrived[-1] * 0.1, rel=0.06)


def test_a_new_session_does_not_count_the_gap_as_robot_time() -> None:
    clock = RobotClock()
    _feed(clock, [k * 0.1 for k in range(10)])
    clock.restart()
    assert clock.on_sip(60.0) == pytest.approx(0.9)
    assert clock.on_sip(60.1) == pytest.approx(1.0)


def test_a_burst_of_queued_sips_after_a_stall_does_not_make_robot_time_race() -> None:
    # pioneer-sim --speed 10: a SIP every 10 ms of host time. The daemon stalls for 1 s; the
    # 100 SIPs sent meanwhile arrive together, then the stream goes on as before.
    clock, t = RobotClock(), 0.0
    for _ in range(40):
        clock.on_sip(t)
        t += 0.01
    before = clock.on_sip(t)
    t += 1.0
    for k in range(100):
        clock.on_sip(t + k * 1e-5)
        assert clock.rate == pytest.approx(10.0, rel=0.05)
    t += 0.01
    for _ in range(100):
        clock.on_sip(t)
        assert clock.rate == pytest.approx(10.0, rel=0.05)
        t += 0.01
    # The stall counts as the 10 s of robot time it lasted, the burst as nothing more.
    assert clock.robot_s - before == pytest.approx(10.0 + 100 * 0.1, rel=0.05)


def test_a_clean_link_holds_a_command_for_one_period() -> None:
    clock = RobotClock()
    _feed(clock, [k * 0.01 for k in range(80)])
    assert clock.missed_fraction == 0.0
    assert clock.sip_wait_s() == pytest.approx(0.1)


@pytest.mark.parametrize(("every", "periods"), [(10, 2), (4, 3), (3, 3)])
def test_over_a_lossy_link_a_command_holds_until_the_next_sip_that_arrives(
    every: int, periods: int
) -> None:
    # Every SIP whose index is a multiple of ``every`` is lost: a share of 1 / every, and
    # (1 / every) ** periods is the first power at or under 5 %.
    clock = RobotClock()
    arrived = [k for k in range(300) if k < 12 or k % every]
    _feed(clock, [k * 0.1 for k in arrived])
    assert clock.missed_fraction == pytest.approx(1 / every, abs=0.02)
    assert clock.sip_wait_s() == pytest.approx(periods * 0.1)


def test_at_the_stress_suites_loss_a_command_holds_five_periods() -> None:
    rng = np.random.default_rng(5)
    clock = RobotClock()
    arrived = [k for k in range(600) if k < 12 or rng.random() > 0.45]
    _feed(clock, [k * 0.1 + rng.uniform(0.0, 0.02) for k in arrived])
    # The last window lost 0.48 of its SIPs (45 % on average): 0.48 ** 4 = 5.3 % > 5 %, and
    # 0.48 ** 5 = 2.5 %, so five periods.
    assert clock.missed_fraction == pytest.approx(0.479, abs=0.002)
    assert clock.sip_wait_s() == pytest.approx(0.5)


def _behind(clock: RobotClock, *, count_overtaken: bool, seed: int = 3) -> int:
    """pioneer-sim --speed 20 (a SIP every 5 ms of host time), read by a daemon whose cycles
    take 5 to 10 ms, one in ten 10 to 50 ms more (the host gave the CPU to another process):
    at each cycle the SIPs that came meanwhile are read together, and the newest runs the
    cycle. Returns the SIPs sent."""
    rng = np.random.default_rng(seed)
    period, t, sent = 0.005, 0.0, 0
    while sent < 2000:
        t = max(t, sent * period)  # idle: wait for the next SIP
        came = int(t / period + 1e-9) + 1 - sent  # the SIPs sent by now, not yet read
        clock.on_sip(t, received=came if count_overtaken else 1)
        sent += came
        t += rng.uniform(0.005, 0.010)
        if rng.random() < 0.1:
            t += rng.uniform(0.010, 0.050)
    return sent


def test_a_daemon_that_falls_behind_counts_the_sips_it_overtook() -> None:
    counted, uncounted = RobotClock(), RobotClock()
    sent = _behind(counted, count_overtaken=True)
    _behind(uncounted, count_overtaken=False)
    # Most intervals between cycles are longer than one period: unless the SIPs overtaken
    # are counted, the period comes out long and robot time slow.
    assert uncounted.rate < 0.8 * 20.0
    assert counted.rate == pytest.approx(20.0, rel=0.03)
    assert counted.robot_s == pytest.approx((sent - 1) * 0.1, rel=0.03)
    # The longest wait of the last 30 s: a 50 ms stall on top of a 10 ms cycle is 12 SIPs.
    assert 0.9 <= counted.host_stall_s <= 1.2


def test_received_is_at_least_the_sip_itself() -> None:
    with pytest.raises(ValueError, match="received must be at least 1, not 0"):
        RobotClock().on_sip(0.0, received=0)


def test_the_longest_recent_stall_is_kept_for_thirty_seconds_of_robot_time() -> None:
    clock, t = RobotClock(), 0.0
    for _ in range(40):  # 10x
        t += 0.01
        clock.on_sip(t)
    assert clock.host_stall_s == 0.0
    t += 0.05
    clock.on_sip(t, received=6)  # five SIPs overtaken
    t += 0.03
    clock.on_sip(t, received=3)  # then two
    assert clock.host_stall_s == pytest.approx(0.5)
    for _ in range(290):  # 29 s more
        t += 0.01
        clock.on_sip(t)
    assert clock.host_stall_s == pytest.approx(0.5)
    for _ in range(20):
        t += 0.01
        clock.on_sip(t)
    assert clock.host_stall_s == 0.0


def test_sips_owed_from_before_the_session_are_not_a_stall() -> None:
    clock = RobotClock()
    clock.on_sip(0.0, received=4)
    assert clock.host_stall_s == 0.0
