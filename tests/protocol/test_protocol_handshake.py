"""Client handshake state machine with time passed in: no sleeps, numbers for time (§2.2)."""

import pytest

from protocol import (
    Command,
    Handshake,
    HandshakeState,
    LocalProtocolError,
    ResetPacket,
    RobotIdentity,
    Sip,
    StreamDecoder,
    SyncReply,
    UnknownPacket,
    decode_command,
    encode_command,
    encode_packet,
)

SYNC0 = bytes.fromhex("FA FB 03 00 00 00")
SYNC1 = bytes.fromhex("FA FB 03 01 00 01")
SYNC2 = bytes.fromhex("FA FB 03 02 00 02")
OPEN1 = bytes.fromhex("FA FB 06 01 3B 01 00 02 3B")
CLOSE1 = bytes.fromhex("FA FB 06 02 3B 01 00 03 3B")
SYNC2_REPLY = SyncReply(2, "EmuBot", "Pioneer", "p2de")


def _connect(hs: Handshake, t: float = 0.0) -> list[bytes]:
    sent = [hs.start(t)]
    for k in (0, 1):
        sent.append(hs.receive(SyncReply(k), t + 0.07 * (k + 1)))
    sent.append(hs.receive(SYNC2_REPLY, t + 0.21))
    return sent


def test_happy_path_sends_arias_bytes_and_ends_connected() -> None:
    hs = Handshake()
    assert hs.state is HandshakeState.IDLE and hs.next_deadline() is None
    sent = _connect(hs)
    assert sent == [SYNC0, SYNC1, SYNC2, OPEN1]
    assert hs.state is HandshakeState.CONNECTED and hs.done
    assert hs.identity == RobotIdentity("EmuBot", "Pioneer", "p2de")
    assert hs.next_deadline() is None and hs.failure_reason is None
    assert hs.tries == 3 and hs.misses == 0
    # After CONNECTED, packets are the caller's business.
    assert hs.receive(Sip(), 1.0) == b"" and hs.state is HandshakeState.CONNECTED


def test_bare_open_and_close_when_asked() -> None:
    hs = Handshake(open_arg=None, close_arg=None)
    assert _connect(hs)[-1] == encode_command(Command.OPEN)
    hs = Handshake(close_arg=None)
    hs.start(0.0)
    assert hs.receive(Sip(), 0.1) == encode_command(Command.CLOSE)


def test_deadline_is_per_step() -> None:
    hs = Handshake(step_timeout_s=1.0)
    hs.start(5.0)
    assert hs.next_deadline() == 6.0
    hs.receive(SyncReply(0), 5.5)
    assert hs.state is HandshakeState.SYNC1 and hs.next_deadline() == 6.5
    assert hs.handle_timer(6.4) == b""  # before the deadline nothing happens


def test_timeout_restarts_at_sync0_then_gives_up() -> None:
    hs = Handshake(step_timeout_s=1.0, give_up_after_misses=5, dislodge_after_misses=3)
    hs.start(0.0)
    hs.receive(SyncReply(0), 0.1)
    t = 0.1
    sent = []
    while not hs.done:
        deadline = hs.next_deadline()
        assert deadline is not None
        t = deadline
        sent.append(hs.handle_timer(t))
    # Misses 1-3: SYNC0; 4-5: OPEN(1) to dislodge, then SYNC0; the 6th: give up.
    assert sent == [SYNC0, SYNC0, SYNC0, OPEN1 + SYNC0, OPEN1 + SYNC0, b""]
    assert hs.state is HandshakeState.FAILED and hs.misses == 6
    assert hs.failure_reason is not None and "6 timeouts" in hs.failure_reason
    assert hs.next_deadline() is None


def test_recovers_after_a_missed_reply() -> None:
    hs = Handshake()
    hs.start(0.0)
    assert hs.handle_timer(1.0) == SYNC0
    assert hs.receive(SyncReply(0), 1.1) == SYNC1
    assert hs.receive(SyncReply(1), 1.2) == SYNC2
    assert hs.receive(SYNC2_REPLY, 1.3) == OPEN1
    assert hs.state is HandshakeState.CONNECTED and hs.misses == 1


def test_already_open_robot_gets_close_then_drain_then_sync0() -> None:
    # §2.2 / §9: SYNC0 -> SIP -> CLOSE(1) -> ~200 ms -> SYNC0, SYNC1, SYNC2.
    hs = Handshake(drain_s=0.2)
    assert hs.start(0.0) == SYNC0
    assert hs.receive(Sip(type=0x32), 0.05) == CLOSE1
    assert hs.state is HandshakeState.CLOSING
    assert hs.next_deadline() == pytest.approx(0.25)
    # Further SIPs during the drain: CLOSE again (ARIA does), deadline unchanged.
    assert hs.receive(Sip(type=0x32), 0.15) == CLOSE1
    assert hs.receive(UnknownPacket(0x90), 0.16) == b""
    assert hs.next_deadline() == pytest.approx(0.25)
    assert hs.handle_timer(0.2) == b""
    assert hs.handle_timer(0.25) == SYNC0
    assert hs.receive(SyncReply(0), 0.3) == SYNC1
    assert hs.receive(SyncReply(1), 0.4) == SYNC2
    assert hs.receive(SYNC2_REPLY, 0.5) == OPEN1
    assert hs.state is HandshakeState.CONNECTED and hs.close_rounds == 1


def test_moving_sip_0x33_also_triggers_the_recovery() -> None:
    hs = Handshake()
    hs.start(0.0)
    hs.receive(SyncReply(0), 0.1)
    assert hs.receive(Sip(type=0x33), 0.2) == CLOSE1


def test_robot_that_never_stops_streaming_fails() -> None:
    hs = Handshake(max_close_rounds=2)
    hs.start(0.0)
    t = 0.0
    for _ in range(2):
        t += 0.1
        assert hs.receive(Sip(), t) == CLOSE1
        t = hs.next_deadline() or t
        assert hs.handle_timer(t) == SYNC0
    assert hs.receive(Sip(), t + 0.1) == b""
    assert hs.state is HandshakeState.FAILED
    assert "still streaming SIPs after 2 CLOSE rounds" in (hs.failure_reason or "")


@pytest.mark.parametrize(
    "reply",
    [SyncReply(1), SyncReply(2, "a", "b", "c"), ResetPacket(0xFF), ResetPacket(0xFE),
     UnknownPacket(0x90, b"x" * 8), Sip(type=0x34)],
)  # fmt: skip
def test_unexpected_replies_restart_at_sync0(reply: object) -> None:
    hs = Handshake()
    hs.start(0.0)
    assert hs.receive(reply, 0.1) == SYNC0  # type: ignore[arg-type]
    assert hs.state is HandshakeState.SYNC0 and hs.restarts == 1
    assert hs.next_deadline() == pytest.approx(1.1)


def test_out_of_order_reply_in_sync2_restarts() -> None:
    hs = Handshake()
    hs.start(0.0)
    hs.receive(SyncReply(0), 0.1)
    hs.receive(SyncReply(1), 0.2)
    assert hs.receive(SyncReply(0), 0.3) == SYNC0


def test_max_tries_bounds_a_flood_of_wrong_replies() -> None:
    hs = Handshake(max_tries=10)
    hs.start(0.0)
    for i in range(20):
        hs.receive(UnknownPacket(0x60), 0.01 * i)
    assert hs.state is HandshakeState.FAILED and hs.tries == 10
    assert "after 10 SYNC packets" in (hs.failure_reason or "")


def test_open_delay_waits_one_cycle_like_aria() -> None:
    hs = Handshake(open_delay_s=0.1)
    sent = _connect(hs, t=1.0)
    assert sent[-1] == b"" and hs.state is HandshakeState.OPENING
    assert hs.identity is not None
    assert hs.next_deadline() == pytest.approx(1.31)
    assert hs.handle_timer(1.30) == b""
    assert hs.handle_timer(1.31) == OPEN1
    assert hs.state is HandshakeState.CONNECTED


def test_receive_body_uses_the_type_byte_for_malformed_packets() -> None:
    hs = Handshake()
    hs.start(0.0)
    assert hs.receive_body(b"\x32\x01\x02", 0.1) == CLOSE1  # a cut-short SIP is still a SIP
    hs = Handshake()
    hs.start(0.0)
    assert hs.receive_body(b"\x90\x01", 0.1) == SYNC0
    assert hs.receive_body(b"", 0.2) == b""


def test_missing_sync2_strings_give_empty_identity_fields() -> None:
    hs = Handshake()
    hs.start(0.0)
    hs.receive(SyncReply(0), 0.1)
    hs.receive(SyncReply(1), 0.2)
    hs.receive(SyncReply(2, "bot"), 0.3)
    assert hs.identity == RobotIdentity("bot", "", "")


def test_bad_parameters_and_double_start() -> None:
    with pytest.raises(LocalProtocolError, match="step_timeout_s 0 must be > 0"):
        Handshake(step_timeout_s=0)
    with pytest.raises(LocalProtocolError, match="max_tries 0 must be >= 1"):
        Handshake(max_tries=0)
    with pytest.raises(ValueError, match="OPEN: int argument 70000"):
        Handshake(open_arg=70000)
    hs = Handshake()
    hs.start(0.0)
    with pytest.raises(LocalProtocolError, match="already started"):
        hs.start(0.1)


def test_against_a_byte_level_robot_that_is_already_open() -> None:
    """Drive the machine with real bytes through two StreamDecoders, like daemon and robot."""
    to_robot, to_client = StreamDecoder(), StreamDecoder()
    robot_open = True
    robot_sync = 0
    sip = encode_packet(Sip(type=0x32))

    def robot(data: bytes) -> bytes:
        nonlocal robot_open, robot_sync
        out = b""
        for body in to_robot.feed(data):
            cmd = decode_command(body)
            if robot_open:
                if cmd.command == Command.CLOSE:
                    robot_open, robot_sync = False, 0
            elif cmd.command == robot_sync and robot_sync < 2:
                out += encode_command(robot_sync)  # echo SYNC0/SYNC1
                robot_sync += 1
            elif cmd.command == 2 and robot_sync == 2:
                out += encode_packet(SYNC2_REPLY)
                robot_sync = 3
            elif cmd.command == Command.OPEN and robot_sync == 3:
                robot_open = True
        return out

    hs = Handshake()
    t = 0.0
    wire = hs.start(t)
    for _ in range(100):
        if hs.done:
            break
        reply = robot(wire) + (sip if robot_open else b"")
        t += 0.1
        wire = b"".join(hs.receive_body(body, t) for body in to_client.feed(reply))
        wire += hs.handle_timer(t)
    assert hs.state is HandshakeState.CONNECTED
    assert hs.identity == RobotIdentity("EmuBot", "Pioneer", "p2de")
    assert hs.close_rounds == 1
    robot(wire)
    assert robot_open
