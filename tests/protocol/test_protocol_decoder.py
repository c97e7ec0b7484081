"""Streaming decoder: whole, byte at a time, garbage around, and the zigpy-znp resync cases."""

import contextlib
import random

import pytest
from hypothesis import given
from hypothesis import strategies as st

from protocol import (
    P2OS_MAX_BYTE_COUNT,
    Command,
    DecoderStats,
    LocalProtocolError,
    ProtocolError,
    Sip,
    SonarReading,
    StreamDecoder,
    SyncReply,
    decode_command,
    decode_packet,
    encode_command,
    encode_frame,
    encode_packet,
)

SIP = encode_packet(
    Sip(
        type=0x33, x_raw=100, y_raw=200, th_raw=-5, left_vel_raw=250, right_vel_raw=260,
        battery_dv=130, flags=1, sonar=tuple(SonarReading(i, 400 + i) for i in range(8)),
        grip_state=0, anport=0, analog=0, digin=0, digout=0,
    )
)  # fmt: skip
SYNC2 = encode_packet(SyncReply(2, "EmuBot", "Pioneer", "p2de"))
VEL = encode_command(Command.VEL, -200)
STOP = encode_command(Command.STOP)
FRAMES = [SYNC2, SIP, VEL, STOP, SIP]
BODIES = [f[3:-2] for f in FRAMES]
STREAM = b"".join(FRAMES)


def _feed_all(dec: StreamDecoder, chunks: list[bytes]) -> list[bytes]:
    out: list[bytes] = []
    for chunk in chunks:
        out.extend(dec.feed(chunk))
    return out


def _check_accounting(dec: StreamDecoder, delivered: list[bytes]) -> None:
    s = dec.stats
    assert s.bytes_fed == sum(len(b) + 5 for b in delivered) + s.garbage_bytes + dec.pending
    assert s.frames == len(delivered)


def test_whole_stream() -> None:
    dec = StreamDecoder()
    assert dec.feed(STREAM) == BODIES
    assert dec.stats == DecoderStats(bytes_fed=len(STREAM), frames=5)
    assert dec.pending == 0


def test_one_byte_at_a_time() -> None:
    dec = StreamDecoder()
    out = _feed_all(dec, [bytes((b,)) for b in STREAM])
    assert out == BODIES
    assert dec.stats.garbage_bytes == 0


@pytest.mark.parametrize("split", range(1, len(STREAM)))
def test_every_split_point(split: int) -> None:
    dec = StreamDecoder()
    assert _feed_all(dec, [STREAM[:split], STREAM[split:]]) == BODIES


def test_garbage_before_between_and_after() -> None:
    junk = b"xyz\x00\xfb\x01"
    stream = junk + SIP + junk + VEL + junk + STOP + junk
    for chunks in ([stream], [bytes((b,)) for b in stream]):
        dec = StreamDecoder()
        out = _feed_all(dec, chunks)
        assert out == [SIP[3:-2], VEL[3:-2], STOP[3:-2]]
        assert dec.stats.garbage_bytes == 4 * len(junk)
        assert dec.stats.bad_checksums == 0
        _check_accounting(dec, out)


def test_stray_header_byte_before_a_real_header_loses_nothing() -> None:
    # ARIA loses this packet (§8.2 item 3); the sliding search does not.
    for prefix in (b"\xfa", b"\xfa\xfa\xfa", b"\xfb\xfa", b"\xfa\xfb"):
        dec = StreamDecoder()
        assert dec.feed(prefix + SIP) == [SIP[3:-2]], prefix


def test_almost_right_checksum_is_not_delivered() -> None:
    for flip in (1, 0x100, 0x8000):
        bad = bytearray(SIP)
        ck = ((bad[-2] << 8) | bad[-1]) ^ flip
        bad[-2:] = bytes((ck >> 8, ck & 0xFF))
        dec = StreamDecoder()
        assert dec.feed(bytes(bad) + VEL) == [VEL[3:-2]]
        assert dec.stats.bad_checksums == 1


def test_corrupted_payload_byte_is_not_delivered() -> None:
    bad = bytearray(SIP)
    bad[10] ^= 0x04
    dec = StreamDecoder()
    assert dec.feed(bytes(bad) + SIP) == [SIP[3:-2]]
    assert dec.stats.bad_checksums == 1


@pytest.mark.parametrize("cut", [3, 4, 10, len(SIP) - 1])
def test_truncated_packet_followed_by_a_good_one(cut: int) -> None:
    # ARIA loses both here (§8.2 item 4): the claimed count swallows the next header.
    stream = SIP[:cut] + SIP + VEL
    for chunks in ([stream], [bytes((b,)) for b in stream]):
        dec = StreamDecoder()
        out = _feed_all(dec, chunks)
        assert out == [SIP[3:-2], VEL[3:-2]]
        _check_accounting(dec, out)


def test_many_truncated_packets_in_a_row() -> None:
    stream = b"".join(SIP[:k] for k in range(3, len(SIP))) + SIP
    dec = StreamDecoder()
    assert dec.feed(stream) == [SIP[3:-2]]


def test_many_stray_start_bytes_one_good_frame_arrives_exactly_once() -> None:
    stray = b"\xfa\xfb" * 50 + b"\xfa" * 20 + b"\xfa\xfb\x05" * 10
    dec = StreamDecoder()
    out = dec.feed(stray + SIP + stray)
    assert out == [SIP[3:-2]]
    out += dec.flush()
    assert out == [SIP[3:-2]]
    _check_accounting(dec, out)


@pytest.mark.parametrize("count", [0, 1, 2, 250, 255])
def test_impossible_count_is_rejected_at_once(count: int) -> None:
    dec = StreamDecoder()
    assert dec.feed(bytes((0xFA, 0xFB, count)) + SIP) == [SIP[3:-2]]
    s = dec.stats
    assert (s.undersize_counts, s.oversize_counts) == ((1, 0) if count < 3 else (0, 1))
    assert dec.pending == 0


def test_max_byte_count_is_a_named_limit() -> None:
    big = encode_frame(b"\x20" + bytes(199))  # byte count 202
    assert StreamDecoder().feed(big) == [big[3:-2]]
    strict = StreamDecoder(max_byte_count=P2OS_MAX_BYTE_COUNT)
    assert strict.feed(big + SIP) == [SIP[3:-2]]
    assert strict.stats.oversize_counts == 1
    lenient = StreamDecoder(max_byte_count=255)
    huge = encode_frame(bytes(253))
    assert lenient.feed(huge) == [huge[3:-2]]
    for bad in (2, 256):
        with pytest.raises(LocalProtocolError, match=f"max_byte_count {bad} is outside 3..255"):
            StreamDecoder(max_byte_count=bad)
    with pytest.raises(LocalProtocolError, match="partial_timeout_s"):
        StreamDecoder(partial_timeout_s=0)


def test_buffer_stays_bounded_on_garbage() -> None:
    rng = random.Random(7)
    dec = StreamDecoder()
    worst = 0
    for _ in range(200):
        dec.feed(bytes(rng.choice(b"\xfa\xfb\x10\xc8\xf9\x00") for _ in range(300)))
        worst = max(worst, dec.pending)
    assert worst <= dec.max_byte_count + 2
    # Garbage without a header byte is never buffered.
    dec = StreamDecoder()
    dec.feed(bytes(range(0, 0xFA)) * 100)
    assert dec.pending == 0


def test_ten_thousand_random_bytes_with_good_packets_inside() -> None:
    rng = random.Random(20240612)
    good = [SIP, SYNC2, VEL, STOP, encode_command(Command.SAY, b"\x05\x10" * 5)]
    pieces: list[bytes] = []
    expected: list[bytes] = []
    size = 0
    while size < 10_000:
        junk = bytes(rng.randrange(256) for _ in range(rng.randrange(0, 120)))
        if rng.random() < 0.3:
            decoy = rng.choice(good)  # a truncated packet (or just its header bytes)
            junk += decoy[: rng.randrange(1, min(12, len(decoy)))]
        frame = rng.choice(good)
        pieces += [junk, frame]
        expected.append(frame[3:-2])
        size += len(junk) + len(frame)
    stream = b"".join(pieces)
    assert stream.count(b"\xfa\xfb") > len(expected)  # there really are decoys
    cuts = sorted(rng.sample(range(1, len(stream)), 400))
    chunks = [stream[a:b] for a, b in zip([0, *cuts], [*cuts, len(stream)], strict=True)]
    dec = StreamDecoder()
    out = _feed_all(dec, chunks) + dec.flush()
    assert out == expected  # each good packet delivered exactly once, in order
    _check_accounting(dec, out)


def test_partial_frame_timeout_with_time_as_an_argument() -> None:
    dec = StreamDecoder(partial_timeout_s=0.1)
    # A header with a large count, then a good SIP inside the bytes it claims.
    assert dec.feed(b"\xfa\xfb\xc8\x32\x01", now=10.0) == []
    assert dec.feed(SIP, now=10.05) == []
    deadline = dec.next_deadline()
    assert deadline == pytest.approx(10.15)
    assert dec.handle_timer(10.1) == []
    assert dec.handle_timer(10.2) == [SIP[3:-2]]
    assert dec.stats.timeouts == 1 and dec.pending == 0
    assert dec.next_deadline() is None


def test_stale_partial_frame_is_dropped_before_new_data() -> None:
    dec = StreamDecoder(partial_timeout_s=0.1)
    dec.feed(SIP[:20], now=1.0)
    assert dec.feed(SIP[20:], now=1.5) == []  # the rest of a stale frame is garbage now
    assert dec.feed(SIP, now=1.6) == [SIP[3:-2]]
    assert dec.stats.timeouts == 1
    # Within the timeout a split frame is joined normally.
    dec.feed(SIP[:20], now=2.0)
    assert dec.feed(SIP[20:], now=2.05) == [SIP[3:-2]]


def test_without_a_timeout_nothing_expires() -> None:
    dec = StreamDecoder()
    dec.feed(SIP[:20], now=0.0)
    assert dec.next_deadline() is None
    assert dec.feed(SIP[20:], now=100.0) == [SIP[3:-2]]


def test_flush_clear_and_reset_stats() -> None:
    dec = StreamDecoder()
    dec.feed(b"\xfa\xfb\x40" + SIP)
    assert dec.flush() == [SIP[3:-2]]
    dec.feed(SIP[:9])
    assert dec.clear() == 9 and dec.pending == 0
    assert dec.stats.garbage_bytes > 0
    dec.reset_stats()
    assert dec.stats == DecoderStats()
    assert dec.flush() == []


def test_accepts_bytearray_and_memoryview() -> None:
    dec = StreamDecoder()
    assert dec.feed(bytearray(SIP)) == [SIP[3:-2]]
    assert dec.feed(memoryview(VEL)) == [VEL[3:-2]]


# ------------------------------------------------------------------ hypothesis
@given(st.lists(st.binary(max_size=64), max_size=20))
def test_never_raises_on_arbitrary_bytes_and_keeps_its_books(chunks: list[bytes]) -> None:
    dec = StreamDecoder()
    out = _feed_all(dec, chunks)
    assert dec.pending <= dec.max_byte_count + 2
    _check_accounting(dec, out)
    for body in out + dec.flush():
        for decode in (decode_packet, decode_command):
            with contextlib.suppress(ProtocolError):
                decode(body)


@given(
    st.lists(
        st.tuples(
            st.binary(max_size=30).map(lambda b: b.replace(b"\xfa", b"")),
            st.sampled_from(FRAMES),
        ),
        max_size=12,
    ),
    st.integers(1, 50),
)
def test_good_frames_in_header_free_garbage_all_arrive(
    pairs: list[tuple[bytes, bytes]], chunk: int
) -> None:
    stream = b"".join(junk + frame for junk, frame in pairs)
    dec = StreamDecoder()
    out = _feed_all(dec, [stream[i : i + chunk] for i in range(0, len(stream), chunk)])
    assert out == [frame[3:-2] for _, frame in pairs]
    assert dec.stats.garbage_bytes == sum(len(junk) for junk, _ in pairs)
