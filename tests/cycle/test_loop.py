"""The per-SIP control cycle, driven with decoded SIPs and numbers for time (no I/O)."""

import math
from typing import Any

import numpy as np
import pytest

from pioneer_bridge.config import Limits, Safety, StartPose
from pioneer_bridge.control.types import Mode, NavInput, NavOutput, Stop, StopReason
from pioneer_bridge.cycle.loop import ControlLoop, arrival_speed_mm_s, converging_speeds
from pioneer_bridge.envelope import Envelope
from pioneer_bridge.logs.record import CYCLE_FIELDS, CycleRecord
from protocol import Command, Sip, SonarReading, StreamDecoder, decode_command, robot_params

P2DE = robot_params("p2de")


def Out(v_mm_s: float, w_deg_s: float, mode: Mode = Mode.TRACK,  # noqa: N802
        stop: Stop | None = None) -> NavOutput:
    return NavOutput(v_mm_s=v_mm_s, w_deg_s=w_deg_s, mode=mode, stop=stop, eta_min_mm=1.0,
                     phi_min_deg=2.0, theta_a_deg=3.0, i_min=4)


class Scripted:
    """Returns the queued outputs in turn and records its inputs."""

    def __init__(self, *outputs: NavOutput) -> None:
        self.outputs = list(outputs)
        self.inputs: list[NavInput] = []

    def step(self, nav_input: NavInput) -> NavOutput:
        self.inputs.append(nav_input)
        return self.outputs.pop(0) if len(self.outputs) > 1 else self.outputs[0]


ORIGIN = StartPose()


def _loop(nav: Scripted | None, start: StartPose = ORIGIN, **safety_kw: Any) -> ControlLoop:
    cfg = Safety(**{"sonar_max_age_s": 100.0, **safety_kw})
    return ControlLoop(P2DE, start=start, limits=Limits(max_vel_mm_s=400, max_rvel_deg_s=100),
                       safety_cfg=cfg, navigator=nav, trajectory_len=11)


def _commands(data: bytes) -> list[tuple[str, int | None]]:
    return [(Command(decode_command(b).command).name, decode_command(b).int_arg)
            for b in StreamDecoder().feed(data)]


MOTORS_ON = 0x0001


def test_odometry_is_anchored_at_the_start_pose() -> None:
    nav = Scripted(Out(100, 0))
    loop = _loop(nav, StartPose(1000.0, 500.0, 90.0))
    loop.on_sip(Sip(x_raw=200, y_raw=0, flags=MOTORS_ON), 0.0)
    assert (loop.pose.x_mm, loop.pose.y_mm) == pytest.approx((1000.0, 500.0))
    forward_raw = round(1000 / P2DE.dist_conv_mm)
    out = loop.on_sip(Sip(x_raw=200 + forward_raw, y_raw=0, flags=MOTORS_ON), 0.1)
    # 1 m forward in odometry x is 1 m along +y in the world (start heading 90 deg).
    assert out.pose.x_mm == pytest.approx(1000.0, abs=1.0)
    assert out.pose.y_mm == pytest.approx(1500.0, abs=1.0)
    assert math.degrees(out.pose.th_rad) == pytest.approx(90.0)
    assert nav.inputs[-1].y_mm == pytest.approx(1500.0, abs=1.0)


def test_reconnect_keeps_the_world_pose() -> None:
    loop = _loop(Scripted(Out(100, 0)))
    loop.on_sip(Sip(x_raw=0, flags=MOTORS_ON), 0.0)
    loop.on_sip(Sip(x_raw=1000, flags=MOTORS_ON), 0.1)
    before = loop.pose
    loop.session_started(5.0)
    loop.on_sip(Sip(x_raw=0, flags=MOTORS_ON), 5.0)  # the robot's odometry restarted at zero
    assert loop.pose.x_mm == pytest.approx(before.x_mm)


def test_sonar_latest_reading_age_and_front_ring() -> None:
    nav = Scripted(Out(100, 0))
    loop = _loop(nav)
    loop.on_sip(Sip(flags=MOTORS_ON, sonar=(SonarReading(3, 1000), SonarReading(12, 2000))), 1.0)
    out = loop.on_sip(Sip(flags=MOTORS_ON, sonar=(SonarReading(4, 500),)), 1.25)
    assert loop.record(out).sonar_mm[3] == pytest.approx(round(1000 * P2DE.range_conv_mm))
    assert loop.record(out).sonar_mm[12] == pytest.approx(round(2000 * P2DE.range_conv_mm))
    assert loop.record(out).sonar_mm[0] is None
    assert loop.record(out).sonar_age_ms[3] == pytest.approx(250.0)
    assert loop.record(out).sonar_age_ms[4] == pytest.approx(0.0)
    assert len(nav.inputs[-1].sonar_mm) == 8


def test_commands_are_clamped_and_sent_every_cycle_while_moving() -> None:
    loop = _loop(Scripted(Out(1000.0, -250.0)))
    for k in range(3):
        out = loop.on_sip(Sip(flags=MOTORS_ON), k * 0.1)
        assert _commands(out.commands) == [("VEL", 400), ("RVEL", -100)]
    assert out.mode == "track"
    record = loop.record(out)
    assert isinstance(record, CycleRecord) and set(record.as_json()) == set(CYCLE_FIELDS)


def test_standing_still_resends_only_after_resend_s() -> None:
    loop = _loop(Scripted(Out(0.0, 0.0)), resend_s=0.5)
    assert loop.on_sip(Sip(flags=MOTORS_ON), 0.0).commands  # first: always
    assert loop.on_sip(Sip(flags=MOTORS_ON), 0.1).commands == b""
    assert loop.on_sip(Sip(flags=MOTORS_ON), 0.4).commands == b""
    assert _commands(loop.on_sip(Sip(flags=MOTORS_ON), 0.6).commands) == [("VEL", 0), ("RVEL", 0)]


def test_a_stop_is_resent_every_cycle_until_the_wheels_are_at_rest() -> None:
    # A stop lost on a noisy link must not leave the robot rolling for resend_s.
    loop = _loop(Scripted(Out(300.0, 0.0), Out(0.0, 0.0)), resend_s=0.5)
    loop.on_sip(Sip(flags=MOTORS_ON), 0.0)
    rolling = Sip(flags=MOTORS_ON, left_vel_raw=250, right_vel_raw=250)
    for k in range(1, 4):  # the robot still reports 250 mm/s: the stop goes out each cycle
        out = loop.on_sip(rolling, k * 0.1)
        assert _commands(out.commands) == [("VEL", 0), ("RVEL", 0)]
    turning = Sip(flags=MOTORS_ON, left_vel_raw=-40, right_vel_raw=40)  # on the spot
    assert _commands(loop.on_sip(turning, 0.4).commands) == [("VEL", 0), ("RVEL", 0)]
    # At rest: the resend_s rule again, counted from the last stop sent (0.4 s).
    assert loop.on_sip(Sip(flags=MOTORS_ON), 0.5).commands == b""
    assert loop.on_sip(Sip(flags=MOTORS_ON), 0.8).commands == b""
    assert _commands(loop.on_sip(Sip(flags=MOTORS_ON), 0.95).commands) == [("VEL", 0), ("RVEL", 0)]

def test_estop_and_stall_stop_the_robot_and_fresh_data_resumes() -> None:
    loop = _loop(Scripted(Out(300.0, 10.0)))
    out = loop.on_sip(Sip(flags=MOTORS_ON | 0x0020), 0.0)
    assert out.mode == "stop" and out.stop == Stop(StopReason.ESTOP)
    assert _commands(out.commands) == [("VEL", 0), ("RVEL", 0)]
    assert loop.record(out).estop is True
    out = loop.on_sip(Sip(flags=MOTORS_ON, stall_bumpers=0x0100), 0.1)
    assert out.stop == Stop(StopReason.STALL, "right wheel") and loop.record(out).stall is True
    out = loop.on_sip(Sip(flags=MOTORS_ON), 0.2)
    assert out.mode == "track"
    assert _commands(out.commands) == [("VEL", 300), ("RVEL", 10)]


def test_stale_sonar_stops() -> None:
    loop = _loop(Scripted(Out(300.0, 0.0)), sonar_max_age_s=0.5)
    loop.on_sip(Sip(flags=MOTORS_ON, sonar=tuple(SonarReading(i, 900) for i in range(8))), 0.0)
    assert loop.on_sip(Sip(flags=MOTORS_ON), 0.4).mode == "track"
    out = loop.on_sip(Sip(flags=MOTORS_ON), 0.6)
    assert out.mode == "stop" and out.stop is not None
    assert out.stop.reason is StopReason.SONAR_STALE


def test_operator_stop_and_end_of_path() -> None:
    loop = _loop(Scripted(Out(300.0, 0.0), Out(300.0, 0.0), Out(0.0, 0.0, mode=Mode.DONE)))
    loop.operator_stop = True
    assert loop.on_sip(Sip(flags=MOTORS_ON), 0.0).stop == Stop(StopReason.OPERATOR)
    loop.operator_stop = False
    assert loop.on_sip(Sip(flags=MOTORS_ON), 0.1).mode == "track"
    out = loop.on_sip(Sip(flags=MOTORS_ON), 0.2)
    assert out.mode == "done" and out.stop == Stop(StopReason.END_OF_PATH)
    assert loop.progress() == 1.0


def test_no_path_stands_still() -> None:
    out = _loop(None).on_sip(Sip(flags=MOTORS_ON), 0.0)
    assert out.mode == "stop" and out.stop == Stop(StopReason.NO_PATH)
    assert _commands(out.commands) == [("VEL", 0), ("RVEL", 0)]


def test_navigator_stop_mode_is_passed_on() -> None:
    no_rule = Stop(StopReason.NO_RULE, "in track")
    loop = _loop(Scripted(Out(0.0, 0.0, mode=Mode.STOP, stop=no_rule)))
    out = loop.on_sip(Sip(flags=MOTORS_ON), 0.0)
    assert out.mode == "stop" and out.stop == no_rule
    assert loop_record_text(out) == "no rule fired: in track"


def loop_record_text(out: Any) -> str | None:
    return None if out.stop is None else str(out.stop)


def test_stale_sip_stop_from_the_timer_once_per_quiet_spell() -> None:
    loop = _loop(Scripted(Out(1.0, 0.0)), sip_stale_s=0.3)
    loop.on_sip(Sip(flags=MOTORS_ON), 1.0)
    assert loop.on_quiet(1.2) is None
    quiet = loop.on_quiet(1.4)
    assert quiet is not None
    stop, commands = quiet
    assert stop == Stop(StopReason.SIP_STALE, "last SIP 400 ms ago")
    assert _commands(commands) == [("VEL", 0), ("RVEL", 0)]
    assert loop.on_quiet(1.6) is None  # once
    loop.on_sip(Sip(flags=MOTORS_ON), 1.7)
    assert loop.on_quiet(2.1) is not None  # a new quiet spell stops again


def _loop_at(period_s: float) -> tuple[ControlLoop, float]:
    """A loop that has seen 30 SIPs ``period_s`` apart on the host's clock; the last one's time."""
    loop = _loop(Scripted(Out(300.0, 0.0)), sip_stale_s=0.3)
    for k in range(30):
        loop.on_sip(Sip(flags=MOTORS_ON), k * period_s)
    return loop, 29 * period_s


def test_the_quiet_stop_comes_after_300_ms_of_robot_time_at_twice_real_time() -> None:
    # SIPs every 50 ms of host time (pioneer-sim --speed 2): 300 ms of the robot's time
    # without a SIP is 150 ms of the host's, not 300 ms (the robot would drive 600 ms blind).
    loop, last = _loop_at(0.05)
    assert loop.sip_stale_host_s == pytest.approx(0.15)
    assert loop.on_quiet(last + 0.14) is None
    quiet = loop.on_quiet(last + 0.16)
    assert quiet is not None and quiet[0] == Stop(StopReason.SIP_STALE, "last SIP 320 ms ago")


def test_the_quiet_stop_waits_at_least_100_ms_of_host_time() -> None:
    # At --speed 10, 300 ms of robot time would be 30 ms: below a loaded host's jitter.
    loop, last = _loop_at(0.01)
    assert loop.clock.rate == pytest.approx(10.0)
    assert loop.sip_stale_host_s == pytest.approx(0.1)
    assert loop.on_quiet(last + 0.09) is None
    assert loop.on_quiet(last + 0.11) is not None


def test_no_sip_at_all_after_the_session_started() -> None:
    loop = _loop(Scripted(Out(1.0, 0.0)), sip_stale_s=0.3)
    loop.session_started(5.0)
    assert loop.on_quiet(5.2) is None
    quiet = loop.on_quiet(5.4)
    assert quiet is not None and quiet[0] == Stop(StopReason.SIP_STALE, "no SIP yet")


def test_motors_off_stops_and_enable_is_retried_a_bounded_number_of_times() -> None:
    from pioneer_bridge.cycle.loop import ENABLE_ATTEMPTS

    loop = _loop(Scripted(Out(300.0, 0.0)))
    loop.session_started(0.0)  # the link sent ENABLE 1 at connect
    sent: list[list[tuple[str, int | None]]] = []
    for k in range(40):
        out = loop.on_sip(Sip(), k * 0.1)  # motors flag never comes
        assert out.mode == "stop" and out.stop is not None
        assert out.stop.reason is StopReason.MOTORS_OFF
        assert ("VEL", 300) not in _commands(out.commands)  # never drive disabled motors
        sent.append([c for c in _commands(out.commands) if c[0] == "ENABLE"])
    assert sum(len(s) for s in sent) == ENABLE_ATTEMPTS
    assert sent[5] == [("ENABLE", 1)] and sent[10] == [("ENABLE", 1)]  # every 0.5 s
    assert out.stop is not None and "press the motors button" in str(out.stop)
    out = loop.on_sip(Sip(flags=MOTORS_ON), 4.0)
    assert out.mode == "track" and _commands(out.commands) == [("VEL", 300), ("RVEL", 0)]


def test_after_an_estop_the_motors_are_never_re_enabled_without_a_resume() -> None:
    loop = _loop(Scripted(Out(300.0, 0.0)))
    loop.session_started(0.0)
    loop.on_sip(Sip(flags=MOTORS_ON), 0.0)
    assert loop.on_sip(Sip(flags=0x0020), 0.1).stop == Stop(StopReason.ESTOP)
    for k in range(2, 30):  # released: motors off until a person resumes
        out = loop.on_sip(Sip(), k * 0.1)
        assert out.stop is not None and out.stop.reason is StopReason.MOTORS_OFF
        assert "ctl resume" in str(out.stop)
        assert not any(c[0] == "ENABLE" for c in _commands(out.commands))
    loop.request_enable()
    assert ("ENABLE", 1) in _commands(loop.on_sip(Sip(), 3.0).commands)


def test_the_battery_stop_latches_at_the_shutdown_voltage_until_resume() -> None:
    from pioneer_bridge.cycle.loop import BatteryLimits

    loop = _loop(Scripted(Out(300.0, 0.0)))
    loop.battery = BatteryLimits(low_v=11.5, shutdown_v=11.0)
    assert loop.on_sip(Sip(flags=MOTORS_ON, battery_dv=120), 0.0).mode == "track"
    out = loop.on_sip(Sip(flags=MOTORS_ON, battery_dv=110), 0.1)
    assert out.stop is not None and out.stop.reason is StopReason.BATTERY
    assert "11.0 V at or below the shutdown voltage 11.0 V" in str(out.stop)
    assert loop.record(out).battery_v == pytest.approx(11.0)
    # at rest the voltage recovers: still stopped
    assert loop.on_sip(Sip(flags=MOTORS_ON, battery_dv=116), 0.2).mode == "stop"
    loop.request_enable()
    assert loop.on_sip(Sip(flags=MOTORS_ON, battery_dv=116), 0.3).mode == "track"


def test_teleop_drives_by_requests_with_a_dead_man() -> None:
    nav = Scripted(Out(300.0, 0.0))
    loop = _loop(nav)
    loop.set_teleop(True)
    out = loop.on_sip(Sip(flags=MOTORS_ON), 0.0)
    assert out.stop == Stop(StopReason.TELEOP_IDLE, "waiting for the first")
    loop.drive(150.0, -20.0, 0.05)
    out = loop.on_sip(Sip(flags=MOTORS_ON), 0.1)
    assert out.mode == "teleop" and _commands(out.commands) == [("VEL", 150), ("RVEL", -20)]
    assert loop.on_sip(Sip(flags=MOTORS_ON), 0.5).mode == "teleop"
    out = loop.on_sip(Sip(flags=MOTORS_ON), 0.6)  # 0.55 s after the request
    assert out.mode == "stop" and out.stop is not None
    assert out.stop.reason is StopReason.TELEOP_IDLE
    assert _commands(out.commands) == [("VEL", 0), ("RVEL", 0)]
    assert nav.inputs == []  # the navigator is not stepped in teleop
    loop.drive(1000.0, 0.0, 0.65)  # still clamped, and still under the safety stops
    out = loop.on_sip(Sip(flags=MOTORS_ON | 0x0020), 0.7)
    assert out.stop == Stop(StopReason.ESTOP)
    loop.set_teleop(False)
    assert loop.on_sip(Sip(flags=MOTORS_ON), 0.8).mode == "track"


def test_the_forward_speed_is_held_to_what_stops_at_the_end_of_the_path() -> None:
    # [limits] decel_mm_s2 = 300 (the default): from v the robot brakes within v^2 / 600 mm.
    def sent_vel(to_go_mm: float | None) -> int | None:
        out = NavOutput(v_mm_s=400.0, w_deg_s=0.0, mode=Mode.TRACK, i_min=4, to_go_mm=to_go_mm)
        loop = _loop(Scripted(out))
        return dict(_commands(loop.on_sip(Sip(flags=MOTORS_ON), 0.0).commands))["VEL"]

    assert sent_vel(None) == 400 and sent_vel(5000.0) == 400  # far from the end: the clamp only
    assert sent_vel(100.0) == round(math.sqrt(2 * 300 * (100 + 100)))  # 346 mm/s
    assert sent_vel(0.0) == round(math.sqrt(2 * 300 * 100))  # at G_N: 245 mm/s, 100 mm to stop
    assert arrival_speed_mm_s(-50.0, 300.0) == arrival_speed_mm_s(0.0, 300.0)


def test_by_default_only_a_sonar_silent_for_six_firings_stops_the_robot() -> None:
    # Readings lost with their SIPs (three in a row: 1 s) are no reason to stop; a sonar that
    # has not reported for 2 s (six firings 320 ms apart) has stopped working.
    loop = ControlLoop(P2DE, start=ORIGIN, limits=Limits(), safety_cfg=Safety(),
                       navigator=Scripted(Out(300.0, 0.0)), trajectory_len=11)
    ring = tuple(SonarReading(i, 900) for i in range(8))
    loop.on_sip(Sip(flags=MOTORS_ON, sonar=ring), 0.0)
    assert loop.on_sip(Sip(flags=MOTORS_ON, sonar=ring[1:]), 1.5).mode == "track"  # sonar 0: 1.5 s
    out = loop.on_sip(Sip(flags=MOTORS_ON, sonar=ring[1:]), 2.1)
    assert out.mode == "stop" and out.stop is not None
    assert out.stop == Stop(StopReason.SONAR_STALE, "sonar 0 older than 2000 ms")


def test_a_sonar_is_stale_by_robot_time_against_an_emulator_at_ten_times_speed() -> None:
    # SIPs every 10 ms of host time, as from `pioneer-sim --speed 10`: the robot clock's rate
    # is 10, so 0.25 s of host time is 2.5 s of the robot's, past the 2 s limit.
    loop = ControlLoop(P2DE, start=ORIGIN, limits=Limits(), safety_cfg=Safety(),
                       navigator=Scripted(Out(300.0, 0.0)), trajectory_len=11)
    ring = tuple(SonarReading(i, 900) for i in range(8))
    t = 0.0
    for _ in range(30):  # the clock learns the rate; every sonar keeps reporting
        out = loop.on_sip(Sip(flags=MOTORS_ON, sonar=ring), t)
        t += 0.01
    assert out.mode == "track" and loop.clock.rate == pytest.approx(10.0)
    for _ in range(15):  # sonar 0 silent for 0.15 s host = 1.5 s robot: still driving
        out = loop.on_sip(Sip(flags=MOTORS_ON, sonar=ring[1:]), t)
        t += 0.01
    assert out.mode == "track"
    for _ in range(10):  # 0.25 s host = 2.5 s robot
        out = loop.on_sip(Sip(flags=MOTORS_ON, sonar=ring[1:]), t)
        t += 0.01
    assert out.stop is not None and out.stop.reason is StopReason.SONAR_STALE


def test_the_envelope_sweeps_from_the_speeds_the_robot_converges_on() -> None:
    # Limits(): 300 mm/s^2 and 100 deg/s^2. Over 0.15 s the robot gets 45 mm/s and 15 deg/s
    # closer to the last command, and never past it.
    limits = Limits()
    assert converging_speeds(0.0, 5.0, (300, 60), limits, 0.15) == pytest.approx((45.0, 20.0))
    assert converging_speeds(290.0, 55.0, (300, 60), limits, 0.15) == pytest.approx((300, 60))
    assert converging_speeds(200.0, -10.0, (0, 0), limits, 0.15) == pytest.approx((155, 0.0))


class _HoldSpy(Envelope):
    """The envelope, keeping the hold of every command it checks."""

    def __init__(self) -> None:
        super().__init__(P2DE)
        self.holds: list[float | None] = []

    def limit(self, *args: Any, **kwargs: Any) -> Any:
        self.holds.append(kwargs.get("hold_s"))
        return super().limit(*args, **kwargs)


def _driving(spy: _HoldSpy) -> tuple[ControlLoop, Sip]:
    """A loop asked for 300 mm/s straight on, and a SIP whose front ring sees nothing."""
    loop = ControlLoop(P2DE, start=ORIGIN, limits=Limits(), safety_cfg=Safety(),
                       navigator=Scripted(Out(300.0, 0.0)), trajectory_len=11, envelope=spy)
    return loop, Sip(flags=MOTORS_ON, sonar=tuple(SonarReading(i, 4000) for i in range(8)))


def test_over_a_lossy_link_the_envelope_checks_each_command_until_the_next_sip() -> None:
    def run(lost: set[int], host_period_s: float = 0.1) -> float | None:
        spy = _HoldSpy()
        loop, sip = _driving(spy)
        for k in range(200):
            if k not in lost:
                loop.on_sip(sip, k * host_period_s)
        return spy.holds[-1]

    assert run(set()) == pytest.approx(0.1)  # a clean link: one SIP period
    # One SIP in three lost: 1/3 ** 3 <= 5 %, so three periods; and the stale-SIP stop
    # (300 ms) bounds it whatever the loss.
    assert run({k for k in range(20, 200) if k % 3 == 0}) == pytest.approx(0.3)
    rng = np.random.default_rng(2)
    assert run({k for k in range(20, 200) if rng.random() < 0.45}) == pytest.approx(0.3)
    # Against an emulator at 10x (a SIP every 10 ms of host time) the stale-SIP stop waits
    # its 100 ms host floor, 1 s of robot time: a command may stay in force that long.
    many_lost = {k for k in range(20, 200) if rng.random() < 0.8}  # 14 periods at 80 %
    assert run(many_lost, host_period_s=0.01) == pytest.approx(1.0)
    assert run(set(), host_period_s=0.01) == pytest.approx(0.1)


def test_sips_a_newer_one_overtook_make_each_command_hold_longer_for_a_while() -> None:
    # The host kept the daemon from seven SIPs: the command written before them was in force
    # seven periods longer than one, and the host may do it again. The hold the envelope
    # sweeps counts them at once, and for 30 s of robot time.
    spy = _HoldSpy()
    loop, sip = _driving(spy)
    holds = spy.holds
    t = 0.0
    for _ in range(100):
        t += 0.01
        out = loop.on_sip(sip, t)
    assert holds[-1] == pytest.approx(0.1) and out.overtaken_sips == 0
    for _ in range(7):
        t += 0.01
        loop.overtaken(sip, t)
    t += 0.01
    out = loop.on_sip(sip, t)
    assert out.overtaken_sips == 7 and loop.record(out).overtaken_sips == 7
    assert holds[-1] == pytest.approx(0.1 + 0.7)
    for _ in range(280):  # 28 s of robot time at 10x
        t += 0.01
        loop.on_sip(sip, t)
    assert holds[-1] == pytest.approx(0.1 + 0.7)
    for _ in range(40):
        t += 0.01
        loop.on_sip(sip, t)
    assert holds[-1] == pytest.approx(0.1)


def test_the_navigator_is_told_which_readings_the_known_map_explains() -> None:
    # A known wall whose face is 1000 mm ahead of the start; sonar 3 (166, 27 mm, 10° left)
    # meets it at (1000 - 166) / cos 10° along its axis.
    from sim.geometry import Box

    face_mm = (1000.0 - 166.0) / math.cos(math.radians(10.0))

    def explained(range_mm: float, known: bool = True) -> Any:
        nav = Scripted(Out(0.0, 0.0))
        envelope = Envelope(P2DE, known_obstacles=[Box(1000.0, -1000.0, 1200.0, 1000.0)]
                            if known else [])
        loop = ControlLoop(P2DE, start=ORIGIN, limits=Limits(), safety_cfg=Safety(),
                           navigator=nav, trajectory_len=11, envelope=envelope)
        raw = round(range_mm / P2DE.range_conv_mm)
        loop.on_sip(Sip(flags=MOTORS_ON), 0.0)
        loop.on_sip(Sip(flags=MOTORS_ON, sonar=(SonarReading(3, raw),)), 0.1)
        return nav.inputs[-1].sonar_explained

    assert explained(face_mm) == [False, False, False, True, False, False, False, False]
    assert explained(face_mm - 300.0) == [False] * 8  # something nearer than the wall
    assert explained(face_mm, known=False) is None  # no map: the navigator is told nothing
