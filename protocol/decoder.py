"""Streaming frame decoder: arbitrary chunks of bytes in, checksum-verified bodies out (§1, §8).

Used for both directions: the daemon feeds it robot bytes, the emulator client bytes.  It is
built to be better than ARIA's receiver (§8.2):

* **Sliding header search.**  The header is found with ``bytes.find(b"\\xfa\\xfb")``, so a stray
  ``FA`` right before a real header (``FA FA FB ...``) loses nothing.
* **Resync inside rejected bytes.**  After a bad checksum or an impossible byte count, only the
  first byte of the rejected frame is dropped and the search resumes at the next ``FA FB`` after
  it.  A truncated packet therefore cannot swallow the packet that follows it: its claimed
  count runs into the next frame, the checksum fails, and the next frame's header is found
  inside the rejected bytes.  Every step drops at least one byte, so it always makes progress.
* **Impossible counts rejected at once.**  A count below 3 (no room for type + checksum) or above
  ``max_byte_count`` is rejected without waiting for the bytes it announces.
* **Bounded buffer.**  At most one pending partial frame is kept: ``max_byte_count + 2`` bytes.
  Garbage is never buffered (a lone trailing ``FA`` is the only byte kept between frames).
* **Counters, not exceptions.**  Rejected input is counted in :attr:`StreamDecoder.stats`; the
  decoder never raises on any input bytes.
* **Optional partial-frame timeout, time as an argument.**  With ``partial_timeout_s`` set,
  ``feed(data, now)`` first discards a partial frame whose last byte arrived more than
  ``partial_timeout_s`` before ``now`` (ARIA gives up after 100 ms without a byte, §7/§8.2),
  rescanning the discarded bytes for complete frames.  ``next_deadline()``/``handle_timer(now)``
  let an event loop expire it without new data.  The decoder never reads a clock.

Accounting invariant: ``bytes_fed == frame bytes delivered + garbage_bytes + pending``.
"""

from __future__ import annotations

from dataclasses import dataclass

from protocol.errors import LocalProtocolError
from protocol.framing import ARCOS_MAX_BYTE_COUNT, HEADER, MAX_BYTE_COUNT, MIN_BYTE_COUNT

__all__ = ["DEFAULT_MAX_BYTE_COUNT", "DecoderStats", "StreamDecoder"]

DEFAULT_MAX_BYTE_COUNT = ARCOS_MAX_BYTE_COUNT
"""249: the largest count any firmware documents (ARCOS, §1.3).  P2OS's own limit is 200 and
ARIA accepts up to 255; 249 accepts every documented packet, and a corrupted count byte of
250..255 is rejected at once instead of holding the stream up for up to 255 bytes."""

_FA = 0xFA


@dataclass(frozen=True, slots=True)
class DecoderStats:
    """A snapshot of what a :class:`StreamDecoder` has seen.

    ``garbage_bytes`` counts every byte dropped without being part of a delivered frame
    (junk between frames, the first byte of each rejected frame, discarded partial frames).
    ``oversize_counts``/``undersize_counts`` count headers whose count byte was above
    ``max_byte_count`` / below 3; ``bad_checksums`` frames that failed the checksum;
    ``timeouts`` partial frames discarded by the timeout or :meth:`StreamDecoder.flush`.
    """

    bytes_fed: int = 0
    frames: int = 0
    garbage_bytes: int = 0
    bad_checksums: int = 0
    oversize_counts: int = 0
    undersize_counts: int = 0
    timeouts: int = 0


class StreamDecoder:
    """Turn a byte stream into checksum-verified frame bodies (type/command byte + data).

    ``max_byte_count`` (3..255, default 249) is the largest byte count accepted: use
    :data:`protocol.framing.P2OS_MAX_BYTE_COUNT` (200) in an emulator that wants P2OS's
    strictness (§8.1), 255 for ARIA's leniency.  ``partial_timeout_s`` (``None`` = never)
    enables the partial-frame timeout described in the module docstring.
    """

    __slots__ = (
        "_bad",
        "_buf",
        "_fed",
        "_frames",
        "_garbage",
        "_last_rx",
        "_max",
        "_over",
        "_timeout",
        "_timeouts",
        "_under",
    )

    def __init__(
        self,
        max_byte_count: int = DEFAULT_MAX_BYTE_COUNT,
        partial_timeout_s: float | None = None,
    ) -> None:
        if not MIN_BYTE_COUNT <= max_byte_count <= MAX_BYTE_COUNT:
            raise LocalProtocolError(
                f"max_byte_count {max_byte_count} is outside {MIN_BYTE_COUNT}..{MAX_BYTE_COUNT}"
            )
        if partial_timeout_s is not None and not partial_timeout_s > 0:
            raise LocalProtocolError(f"partial_timeout_s {partial_timeout_s} must be > 0")
        self._max = max_byte_count
        self._timeout = partial_timeout_s
        self._buf = b""
        self._last_rx: float | None = None
        self._fed = 0
        self._frames = 0
        self._garbage = 0
        self._bad = 0
        self._over = 0
        self._under = 0
        self._timeouts = 0

    @property
    def max_byte_count(self) -> int:
        """The largest byte count accepted."""
        return self._max

    @property
    def pending(self) -> int:
        """Bytes held back as the start of a possible frame (at most ``max_byte_count + 2``)."""
        return len(self._buf)

    @property
    def stats(self) -> DecoderStats:
        """Counters since construction (or :meth:`reset_stats`)."""
        return DecoderStats(
            self._fed,
            self._frames,
            self._garbage,
            self._bad,
            self._over,
            self._under,
            self._timeouts,
        )

    def reset_stats(self) -> None:
        """Zero the counters (the buffered partial frame is kept)."""
        self._fed = self._frames = self._garbage = self._bad = 0
        self._over = self._under = self._timeouts = 0

    def clear(self) -> int:
        """Drop the pending partial frame without scanning it; return how many bytes it held.

        The dropped bytes count as garbage.  Useful after a reconnect or a baud change.
        """
        n = len(self._buf)
        self._garbage += n
        self._buf = b""
        return n

    def next_deadline(self) -> float | None:
        """When a pending partial frame times out, or ``None`` (no timeout or nothing pending)."""
        if self._timeout is None or not self._buf or self._last_rx is None:
            return None
        return self._last_rx + self._timeout

    def handle_timer(self, now: float) -> list[bytes]:
        """Discard a timed-out partial frame (rescanning it); return frames found inside it."""
        deadline = self.next_deadline()
        if deadline is None or now < deadline:
            return []
        return self.flush()

    def flush(self) -> list[bytes]:
        """Treat the stream as ended: deliver complete frames inside the pending bytes and
        discard the rest (counted in ``timeouts`` if a partial frame was pending)."""
        if not self._buf:
            return []
        self._timeouts += 1
        out: list[bytes] = []
        buf = self._buf
        self._buf = b""
        self._scan(buf, out, final=True)
        return out

    def feed(self, data: bytes | bytearray | memoryview, now: float | None = None) -> list[bytes]:
        """Add ``data`` and return the bodies of every complete, checksum-valid frame, in order.

        ``now`` (seconds, any monotonic origin) is only used with ``partial_timeout_s``.
        Never raises on any content of ``data``.
        """
        out: list[bytes] = []
        if now is not None and self._timeout is not None:
            if self._buf and self._last_rx is not None and now - self._last_rx > self._timeout:
                out.extend(self.flush())
            self._last_rx = now
        if not isinstance(data, bytes):
            data = bytes(data)
        self._fed += len(data)
        buf = self._buf + data if self._buf else data
        self._buf = self._scan(buf, out, final=False)
        return out

    def _scan(self, buf: bytes, out: list[bytes], final: bool) -> bytes:
        """Deliver frames from ``buf`` into ``out``; return the unconsumed tail to keep.

        With ``final`` a pending partial frame is rejected (first byte dropped, rescan) instead
        of kept, so nothing is returned.
        """
        find = buf.find
        n = len(buf)
        maxc = self._max
        pos = 0
        garbage = 0
        frames = 0
        while True:
            i = find(HEADER, pos)
            if i < 0:
                # No header: everything is garbage except a trailing FA (half a header).
                keep = n - 1 if (not final and n > pos and buf[n - 1] == _FA) else n
                garbage += keep - pos
                pos = keep
                break
            garbage += i - pos
            if i + 2 >= n:  # count byte not here yet
                if final:
                    garbage += 1
                    pos = i + 1
                    continue
                pos = i
                break
            c = buf[i + 2]
            if c < MIN_BYTE_COUNT or c > maxc:
                if c > maxc:
                    self._over += 1
                else:
                    self._under += 1
                garbage += 1
                pos = i + 1
                continue
            end = i + 3 + c
            if end > n:
                if final:
                    garbage += 1
                    pos = i + 1
                    continue
                pos = i
                break
            # Checksum inline (see framing.checksum): big-endian word sum, odd byte XORed.
            b0 = i + 3
            last = end - 2
            even = b0 + ((c - 2) & ~1)
            ck = ((sum(buf[b0:even:2]) << 8) + sum(buf[b0 + 1 : even : 2])) & 0xFFFF
            if even != last:
                ck ^= buf[even]
            if buf[last] == ck >> 8 and buf[last + 1] == ck & 0xFF:
                out.append(buf[b0:last])
                frames += 1
                pos = end
            else:
                self._bad += 1
                garbage += 1
                pos = i + 1
        self._garbage += garbage
        self._frames += frames
        return buf[pos:] if pos < n else b""
