"""Robot→client packets: golden vectors, every decoder has an encoder, round-trips."""

from dataclasses import fields, replace
from typing import Any

import pytest
from hypothesis import given
from hypothesis import strategies as st

from protocol import (
    CONFIG_FIELDS,
    ConfigPacket,
    EncoderPacket,
    LocalProtocolError,
    ProtocolError,
    RemoteProtocolError,
    ResetPacket,
    RobotPacket,
    Sip,
    SonarReading,
    StreamDecoder,
    SyncReply,
    UnknownPacket,
    decode_command,
    decode_frame,
    decode_packet,
    decode_sip,
    encode_packet,
)

SYNC2_REPLY = bytes.fromhex("FA FB 17 02") + b"EmuBot\0Pioneer\0p2de\0" + bytes.fromhex("91 FC")
MINIMAL_SIP = bytes.fromhex(
    "FA FB 1B 32 01 00 00 00 00 00 00 00 00 00 82 00 00 00 00 00 00 00 00 00 00 00 FF FF 33 7D"
)


def _decode_frame_packet(frame: bytes) -> RobotPacket:
    return decode_packet(decode_frame(frame))


def test_sync2_reply_golden_vector() -> None:
    packet = SyncReply(2, "EmuBot", "Pioneer", "p2de")
    assert encode_packet(packet) == SYNC2_REPLY
    assert _decode_frame_packet(SYNC2_REPLY) == packet


def test_sync0_and_sync1_echoes() -> None:
    for k in (0, 1):
        frame = bytes((0xFA, 0xFB, 3, k, 0, k))
        assert _decode_frame_packet(frame) == SyncReply(k)
        assert encode_packet(SyncReply(k)) == frame


def test_sync2_reply_with_missing_strings_and_trailing_bytes() -> None:
    assert decode_packet(b"\x02") == SyncReply(2)
    assert decode_packet(b"\x02bot\x00Pio") == SyncReply(2, "bot", None, None, b"Pio")
    with pytest.raises(LocalProtocolError, match="subclass given after an absent"):
        encode_packet(SyncReply(2, "a", None, "c"))
    with pytest.raises(LocalProtocolError, match="NUL"):
        encode_packet(SyncReply(2, "a\x00b", "c", "d"))
    with pytest.raises(LocalProtocolError, match="SYNC0 reply carries no strings"):
        encode_packet(SyncReply(0, "x"))


def test_minimal_sip_golden_vector() -> None:
    sip = _decode_frame_packet(MINIMAL_SIP)
    assert sip == Sip(
        type=0x32, x_raw=1, battery_dv=130, grip_state=0, anport=0, analog=0, digin=0xFF,
        digout=0xFF,
    )  # fmt: skip
    assert isinstance(sip, Sip)
    assert sip.battery_x10_dv is None and sip.flags3 is None and sip.sonar == ()
    assert encode_packet(sip) == MINIMAL_SIP


def test_sip_fields_sit_at_their_documented_offsets() -> None:
    sip = Sip(
        type=0x33, x_raw=0x1234, y_raw=0x0567, th_raw=-2, left_vel_raw=-300, right_vel_raw=301,
        battery_dv=128, stall_bumpers=0x0301, control_raw=7, flags=0x0021, compass_raw=90,
        sonar=(SonarReading(3, 1000), SonarReading(15, 65535)), grip_state=1, anport=2,
        analog=3, digin=4, digout=5, battery_x10_dv=1284, charge_state=3, rot_vel_ddeg_s=-57,
        fault_flags=2, lat_vel_mm_s=-1, temperature_c=-127, state_of_charge_pct=99,
        uc_time_us=0xDEADBEEF, flags3=0x01020304,
    )  # fmt: skip
    frame = encode_packet(sip)
    # Offsets from frame start, §4.2.
    assert frame[3] == 0x33
    assert frame[4:6] == b"\x34\x12" and frame[6:8] == b"\x67\x05"
    assert frame[8:10] == b"\xfe\xff"
    assert frame[10:12] == (-300).to_bytes(2, "little", signed=True)
    assert frame[14] == 128 and frame[15:17] == b"\x01\x03"
    assert frame[19:21] == b"\x21\x00" and frame[21] == 90 and frame[22] == 2
    assert frame[23:29] == bytes((3, 0xE8, 0x03, 15, 0xFF, 0xFF))
    assert frame[29:34] == bytes((1, 2, 3, 4, 5))  # grip, anport, analog, digin, digout
    assert frame[34:36] == (1284).to_bytes(2, "little")
    assert frame[-6:-2] == (0x01020304).to_bytes(4, "little")
    assert _decode_frame_packet(frame) == sip
    assert sip.moving and sip.motors_enabled and sip.estop
    assert sip.left_stalled and sip.right_stalled
    assert sip.front_bumpers == 1 and sip.rear_bumpers == 0


def test_sip_tail_is_any_prefix() -> None:
    full = Sip(
        grip_state=1, anport=2, analog=3, digin=4, digout=5, battery_x10_dv=6, charge_state=7,
        rot_vel_ddeg_s=8, fault_flags=9, lat_vel_mm_s=10, temperature_c=11,
        state_of_charge_pct=12, uc_time_us=13, flags3=14,
    )  # fmt: skip
    names = [f.name for f in fields(Sip)][12:-1]
    assert names[0] == "grip_state" and names[-1] == "flags3"
    for k in range(len(names) + 1):
        cleared: dict[str, Any] = {name: None for name in names[k:]}
        partial = replace(full, **cleared)
        assert _decode_frame_packet(encode_packet(partial)) == partial


def test_sip_partial_trailing_field_is_kept_not_misread() -> None:
    body = decode_frame(MINIMAL_SIP) + b"\x01"  # half of BATTERYX10
    sip = decode_sip(body)
    assert sip.battery_x10_dv is None and sip.trailing == b"\x01"
    assert encode_packet(sip)[3:-2] == body


def test_sip_encoder_refuses_a_gap_in_the_tail_and_out_of_range_fields() -> None:
    with pytest.raises(LocalProtocolError, match="digin is set but grip_state before it is None"):
        encode_packet(Sip(digin=3))
    with pytest.raises(LocalProtocolError, match="out of range"):
        encode_packet(Sip(x_raw=70000))
    with pytest.raises(LocalProtocolError, match="out of range"):
        encode_packet(Sip(sonar=(SonarReading(300, 1),)))


@pytest.mark.parametrize(
    ("body", "message"),
    [
        (b"\x32" + bytes(10), "shorter than the fixed part"),
        (b"\x32" + bytes(18) + b"\x02" + bytes(5), "sonar count 2 needs 6 bytes, 5 remain"),
        (b"\x90\x01\x02", "ENCODER 0x90: body of 3 bytes is shorter than 9"),
        (b"", "empty packet body"),
    ],
)
def test_short_bodies_raise_remote_protocol_error(body: bytes, message: str) -> None:
    with pytest.raises(RemoteProtocolError, match=message):
        decode_packet(body)


def test_sip_types_0x30_to_0x34() -> None:
    body = b"\x34" + decode_frame(MINIMAL_SIP)[1:]
    # decode_packet follows ARIA: only 0x32/0x33 are SIPs (§4.1, §11) ...
    assert decode_packet(body) == UnknownPacket(0x34, body[1:])
    # ... decode_sip follows Player/ROS for a caller who wants 0x30-0x34.
    sip = decode_sip(body)
    assert sip.type == 0x34 and sip.x_raw == 1
    assert decode_packet(encode_packet(sip)[3:-2]) == UnknownPacket(0x34, body[1:])
    with pytest.raises(RemoteProtocolError, match="not a SIP type"):
        decode_sip(b"\x20")


def test_config_packet_any_prefix_round_trips() -> None:
    values: dict[str, Any] = {}
    for i, (name, kind) in enumerate(CONFIG_FIELDS):
        values[name] = f"s{i}" if kind == "str" else (-i if kind.startswith("s") else i)
    full = ConfigPacket(**values)
    for k in range(len(CONFIG_FIELDS) + 1):
        cleared: dict[str, Any] = {name: None for name, _ in CONFIG_FIELDS[k:]}
        partial = replace(full, **cleared)
        frame = encode_packet(partial)
        assert frame[3] == 0x20
        assert _decode_frame_packet(frame) == partial


def test_config_layout_as_mobilesim_sends_it() -> None:
    cfg = ConfigPacket(
        robot_class="Pioneer", subclass="p2de", serial_number="SIM", unused_4=0,
        rot_vel_top_deg_s=500, trans_vel_top_mm_s=2200,
    )  # fmt: skip
    body = decode_frame(encode_packet(cfg))
    assert body == b"\x20Pioneer\0p2de\0SIM\0\x00\xf4\x01\x98\x08"
    assert decode_packet(body) == cfg


def test_config_encoder_errors() -> None:
    with pytest.raises(LocalProtocolError, match="name is set but rot_vel_top_deg_s before it"):
        encode_packet(ConfigPacket(robot_class="P", subclass="s", serial_number="", unused_4=0,
                                   name="x"))  # fmt: skip
    with pytest.raises(LocalProtocolError, match="unused_4: 256 does not fit its wire type u8"):
        encode_packet(ConfigPacket("a", "b", "c", 256))
    with pytest.raises(LocalProtocolError, match="robot_class: expected str"):
        encode_packet(ConfigPacket(robot_class=3))  # type: ignore[arg-type]
    too_long = ConfigPacket(robot_class="x" * 300)
    with pytest.raises(LocalProtocolError, match="over the limit 255"):
        encode_packet(too_long)


def test_config_unterminated_string_is_kept_as_trailing() -> None:
    cfg = decode_packet(b"\x20Pioneer\0p2")
    assert cfg == ConfigPacket(robot_class="Pioneer", trailing=b"p2")


def test_encoder_reset_and_unknown_packets() -> None:
    enc = EncoderPacket(-5, 1 << 30)
    assert _decode_frame_packet(encode_packet(enc)) == enc
    assert decode_packet(b"\x90" + (-5).to_bytes(4, "little", signed=True) + bytes(4)) == (
        EncoderPacket(-5, 0)
    )
    with pytest.raises(LocalProtocolError, match="do not fit int32"):
        encode_packet(EncoderPacket(1 << 31, 0))
    assert decode_packet(b"\xff") == ResetPacket(0xFF)
    assert decode_packet(b"\xfe\x01") == ResetPacket(0xFE, b"\x01")
    assert encode_packet(ResetPacket()) == bytes.fromhex("FA FB 03 FF 00 FF")
    with pytest.raises(LocalProtocolError, match="not 0xFE or 0xFF"):
        encode_packet(ResetPacket(0x10))
    assert decode_packet(b"\xf0\x01\x02") == UnknownPacket(0xF0, b"\x01\x02")
    assert _decode_frame_packet(encode_packet(UnknownPacket(0x98, b"abc"))) == UnknownPacket(
        0x98, b"abc"
    )
    with pytest.raises(LocalProtocolError, match="not a robot packet: str"):
        encode_packet("SIP")  # type: ignore[arg-type]


# ------------------------------------------------------------------ hypothesis round-trips
u8, s8 = st.integers(0, 0xFF), st.integers(-128, 127)
u16, s16 = st.integers(0, 0xFFFF), st.integers(-32768, 32767)
u32 = st.integers(0, 0xFFFFFFFF)
_TAIL_KINDS = [u8, u8, u8, u8, u8, u16, u8, s16, u16, s16, s8, u8, u32, u32]


@st.composite
def sips(draw: st.DrawFn) -> Sip:
    """Any encodable SIP: fixed part, up to 40 sonar readings, any prefix of the tail."""
    sonar = draw(st.lists(st.builds(SonarReading, u8, u16), max_size=40))
    k = draw(st.integers(0, len(_TAIL_KINDS)))
    tail: list[Any] = [draw(kind) for kind in _TAIL_KINDS[:k]] + [None] * (len(_TAIL_KINDS) - k)
    return Sip(
        draw(st.sampled_from([0x32, 0x33])), draw(u16), draw(u16), draw(s16), draw(s16),
        draw(s16), draw(u8), draw(u16), draw(s16), draw(u16), draw(u8), tuple(sonar), *tail,
    )  # fmt: skip


_CFG_KINDS = {"u8": u8, "s8": s8, "u16": u16, "s16": s16, "u32": u32}
_cfg_text = st.text(st.characters(min_codepoint=1, max_codepoint=255), max_size=12)


@st.composite
def configs(draw: st.DrawFn) -> ConfigPacket:
    """Any CONFIG prefix whose encoded body fits a frame."""
    k = draw(st.integers(0, len(CONFIG_FIELDS)))
    values: dict[str, Any] = {}
    for name, kind in CONFIG_FIELDS[:k]:
        values[name] = draw(_cfg_text if kind == "str" else _CFG_KINDS[kind])
    return ConfigPacket(**values)


@given(sips())
def test_sip_round_trip(sip: Sip) -> None:
    frame = encode_packet(sip)
    assert StreamDecoder().feed(frame) == [frame[3:-2]]
    assert decode_packet(frame[3:-2]) == sip


@given(configs())
def test_config_round_trip(cfg: ConfigPacket) -> None:
    frame = encode_packet(cfg)
    assert decode_packet(decode_frame(frame)) == cfg


@given(st.sampled_from([0, 1, 2]), _cfg_text, _cfg_text, _cfg_text)
def test_sync_round_trip(k: int, a: str, b: str, c: str) -> None:
    reply = SyncReply(k) if k < 2 else SyncReply(2, a, b, c)
    assert decode_packet(decode_frame(encode_packet(reply))) == reply


_TYPES = st.sampled_from([0, 1, 2, 0x20, 0x32, 0x33, 0x34, 0x90, 0xF0, 0xFE, 0xFF])


@given(_TYPES, st.binary(max_size=252))
def test_every_accepted_body_re_encodes_to_itself(type_byte: int, data: bytes) -> None:
    body = bytes((type_byte,)) + data
    try:
        packet = decode_packet(body)
    except RemoteProtocolError:
        return
    assert encode_packet(packet)[3:-2] == body


@given(
    st.one_of(
        st.binary(max_size=260),
        st.tuples(_TYPES, st.binary(max_size=60)).map(lambda t: bytes((t[0],)) + t[1]),
    )
)
def test_decoders_raise_only_protocol_errors_on_arbitrary_bodies(body: bytes) -> None:
    for decode in (decode_packet, decode_command, decode_sip):
        try:
            decode(body)
        except ProtocolError as exc:
            assert str(exc)  # every error says what was wrong


def test_decoded_packets_are_frozen_and_hashable() -> None:
    sip = decode_packet(decode_frame(MINIMAL_SIP))
    frame = encode_packet(Sip(sonar=(SonarReading(1, 2),)))
    reading = decode_sip(frame[3:-2]).sonar[0]
    with pytest.raises(AttributeError):
        sip.x_raw = 5  # type: ignore[misc, union-attr]
    with pytest.raises(AttributeError):
        reading.index = 5  # type: ignore[misc]
    assert reading == SonarReading(1, 2) and hash(reading) == hash(SonarReading(1, 2))
    assert hash(sip) == hash(decode_packet(decode_frame(MINIMAL_SIP)))
