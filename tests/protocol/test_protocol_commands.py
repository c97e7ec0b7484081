"""Commands: numbers, argument encoding, decoding (the emulator's side), VEL2, bad input."""

import pytest
from hypothesis import given
from hypothesis import strategies as st

from protocol import (
    INT_ARG_MAX,
    INT_ARG_MIN,
    MAX_STRING_ARG_LEN,
    STRING_COMMANDS,
    SYNC0,
    SYNC1,
    SYNC2,
    ArgType,
    Command,
    CommandPacket,
    LocalProtocolError,
    RemoteProtocolError,
    StreamDecoder,
    command_name,
    decode_command,
    decode_frame,
    encode_command,
    encode_command_body,
    pack_vel2,
    unpack_vel2,
)


def test_command_numbers_follow_aria_names() -> None:
    expected = {
        "PULSE": 0, "OPEN": 1, "CLOSE": 2, "POLLING": 3, "ENABLE": 4, "SETA": 5, "SETV": 6,
        "SETO": 7, "MOVE": 8, "ROTATE": 9, "SETRV": 10, "VEL": 11, "HEAD": 12, "DHEAD": 13,
        "SAY": 15, "CONFIG": 18, "ENCODER": 19, "RVEL": 21, "SETRA": 23, "SONAR": 28,
        "STOP": 29, "VEL2": 32, "ESTOP": 55, "BATTERYINFO": 62, "HOSTBAUD": 50,
        "IOREQUEST": 40, "SIM_SET_POSE": 224, "SIM_RESET": 225, "BATTEST": 250,
    }  # fmt: skip
    for name, number in expected.items():
        assert Command[name] == number
    assert (SYNC0, SYNC1, SYNC2) == (0, 1, 2)
    assert (ArgType.POSITIVE_INT, ArgType.NEGATIVE_INT, ArgType.STRING) == (0x3B, 0x1B, 0x2B)
    assert len({int(c) for c in Command}) == len(Command)  # no silent aliases


def test_command_name_of_unknown_number() -> None:
    assert command_name(11) == "VEL"
    assert command_name(14) == "command 14"


def test_open_and_close_with_and_without_int_argument() -> None:
    assert encode_command(Command.OPEN) == bytes.fromhex("FA FB 03 01 00 01")
    assert encode_command(Command.OPEN, 1) == bytes.fromhex("FA FB 06 01 3B 01 00 02 3B")
    bare = decode_command(decode_frame(encode_command(Command.CLOSE)))
    aria = decode_command(decode_frame(encode_command(Command.CLOSE, 1)))
    assert bare == CommandPacket(Command.CLOSE)
    assert aria == CommandPacket(Command.CLOSE, ArgType.POSITIVE_INT, 1)
    assert bare.int_or(1) == 1 and aria.int_or(0) == 1
    assert bare.name == "CLOSE"


def test_negative_int_is_sent_as_magnitude_and_decoded_signed() -> None:
    body = encode_command_body(Command.SETRA, -100)
    assert body == bytes((23, 0x1B, 100, 0))
    assert decode_command(body).int_arg == -100
    assert decode_command(encode_command_body(Command.SETRA, 100)).int_arg == 100
    # Zero is positive (ARIA sends 0x3B 00 00).
    assert encode_command_body(Command.VEL, 0) == bytes((11, 0x3B, 0, 0))


def test_int_argument_range_ends() -> None:
    assert decode_command(encode_command_body(Command.VEL, INT_ARG_MAX)).int_arg == 32767
    assert encode_command_body(Command.VEL, INT_ARG_MIN) == bytes((11, 0x1B, 0x00, 0x80))
    assert decode_command(encode_command_body(Command.VEL, INT_ARG_MIN)).int_arg == -32768


def test_string_argument_is_length_prefixed() -> None:
    body = encode_command_body(Command.SAY, b"\x05\x10")
    assert body == bytes((15, 0x2B, 2, 5, 0x10))
    assert decode_command(body) == CommandPacket(15, ArgType.STRING, None, b"\x05\x10")
    assert encode_command_body(Command.POLLING, "") == bytes((3, 0x2B, 0))
    assert decode_command(bytes((3, 0x2B, 0))).str_arg == b""


def test_decoder_tolerates_arias_trailing_nul_and_comdatan() -> None:
    # comStr: length byte + characters + NUL (the NUL not counted in the length, §1.2).
    comstr = decode_command(bytes((42, 0x2B, 3)) + b"abc\x00")
    assert comstr.str_arg == b"abc" and comstr.extra == b"\x00"
    # comDataN: raw bytes with no length byte; the first data byte cannot be a length.
    comdata = decode_command(bytes((42, 0x2B, 0xC8, 1, 2)))
    assert comdata.arg_type is ArgType.STRING and comdata.str_arg == bytes((0xC8, 1, 2))


def test_decode_command_type_byte_without_value_and_extra_bytes() -> None:
    # ROS/Player send SETO as 07 3B (no value bytes, §3).
    assert decode_command(bytes((7, 0x3B))) == CommandPacket(7, ArgType.POSITIVE_INT, 0)
    # MobileSim's SETO with x, y, th int16s after the type byte: kept as extra.
    seto = decode_command(bytes((7, 0x3B, 1, 0, 2, 0, 3, 0)))
    assert seto.int_arg == 1 and seto.extra == bytes((2, 0, 3, 0))


@pytest.mark.parametrize(
    ("body", "message"),
    [
        (b"", "empty command body"),
        (bytes((11, 0x3B, 1)), "VEL: int argument cut short"),
        (bytes((11, 0x44, 1, 0)), "VEL: unknown argument type byte 0x44"),
    ],
)
def test_decode_command_errors_name_the_command(body: bytes, message: str) -> None:
    with pytest.raises(RemoteProtocolError, match=message):
        decode_command(body)


@pytest.mark.parametrize(
    ("command", "arg", "message"),
    [
        (Command.VEL, 32768, r"VEL: int argument 32768 is outside the 16-bit range -32768\.\.3"),
        (Command.SETA, -32769, r"SETA: int argument -32769 is outside the 16-bit range"),
        (Command.SAY, b"x" * 196, r"SAY: string argument of 196 bytes is over the limit 195"),
        (Command.VEL, 1.5, r"VEL: unknown argument type float"),
        (Command.VEL, [1], r"VEL: unknown argument type list"),
        (Command.ENABLE, True, r"ENABLE: argument must be int, bytes or str, not bool"),
        (Command.VEL, "fast", r"VEL: takes an int argument or none, got a string"),
        (Command.POLLING, 3, r"POLLING: takes a string argument, got int 3"),
        (Command.SAY, "\u263a", r"SAY: string argument is not latin-1"),
        (256, None, r"command number 256 is outside 0\.\.255"),
    ],
)
def test_encoder_bad_input_raises_value_error_naming_command_and_limit(
    command: int, arg: object, message: str
) -> None:
    with pytest.raises(ValueError, match=message) as info:
        encode_command(command, arg)  # type: ignore[arg-type]
    assert isinstance(info.value, LocalProtocolError)


def test_string_at_the_limit_fits_the_p2os_byte_count() -> None:
    frame = encode_command(Command.TTY2, b"y" * MAX_STRING_ARG_LEN)
    assert frame[2] == 200  # the P2OS limit (§1.3)


def test_unknown_command_numbers_take_any_argument() -> None:
    assert decode_command(encode_command_body(14, b"ab")).str_arg == b"ab"
    assert decode_command(encode_command_body(14, -3)).int_arg == -3


def test_vel2_packing_low_byte_right_high_byte_left() -> None:
    assert pack_vel2(-10, 10) == -2550  # §1.2 worked example
    assert unpack_vel2(-2550) == (-10, 10)
    assert unpack_vel2(0xF60A) == (-10, 10)
    assert pack_vel2(1, 0) == 256 and pack_vel2(0, 1) == 1
    assert pack_vel2(-128, 0) == -32768
    packet = decode_command(decode_frame(encode_command(Command.VEL2, pack_vel2(-10, 10))))
    assert packet.int_arg is not None and unpack_vel2(packet.int_arg) == (-10, 10)


@pytest.mark.parametrize(("left", "right"), [(128, 0), (0, -129), (300, 300)])
def test_vel2_wheels_out_of_range_are_refused(left: int, right: int) -> None:
    with pytest.raises(ValueError, match=r"VEL2: (left|right) wheel -?\d+ is outside -128\.\.127"):
        pack_vel2(left, right)


@given(st.integers(-128, 127), st.integers(-128, 127))
def test_vel2_round_trip(left: int, right: int) -> None:
    assert unpack_vel2(pack_vel2(left, right)) == (left, right)


_args = st.one_of(
    st.none(),
    st.integers(INT_ARG_MIN, INT_ARG_MAX),
    st.binary(max_size=MAX_STRING_ARG_LEN),
)


_KNOWN = frozenset(int(c) for c in Command)


@given(st.integers(0, 255), _args)
def test_command_round_trip_through_frame_and_stream_decoder(command: int, arg: object) -> None:
    # Known commands take only their own kind of argument; make the drawn one fit.
    if isinstance(arg, bytes) and command in _KNOWN and command not in STRING_COMMANDS:
        arg = None
    if isinstance(arg, int) and command in STRING_COMMANDS:
        arg = str(arg).encode()
    frame = encode_command(command, arg)  # type: ignore[arg-type]
    bodies = StreamDecoder().feed(frame)
    assert len(bodies) == 1
    packet = decode_command(bodies[0])
    assert packet.command == command
    if arg is None:
        assert packet == CommandPacket(command)
    elif isinstance(arg, int):
        assert packet.int_arg == arg and packet.str_arg is None and packet.extra == b""
    else:
        assert packet.str_arg == arg and packet.arg_type is ArgType.STRING
