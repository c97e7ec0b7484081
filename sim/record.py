"""``--record FILE``: every byte the emulator receives and sends, with timestamps.

Format (JSON lines, UTF-8, one object per line):

* line 1, a header: ``{"format": "pioneer-sim-record", "version": 1, "speed": K, "seed": N}``
* then one line per chunk of bytes as it crossed the link, in order:
  ``{"t_s": 12.3456, "wall_s": 0.2469, "dir": "rx" | "tx", "hex": "fafb0300..."}``
  where ``rx`` is client->robot and ``tx`` robot->client (after fault injection, i.e. the bytes
  really sent), ``t_s`` is simulated seconds and ``wall_s`` wall seconds since start-up;
* and connection events: ``{"t_s": ..., "wall_s": ..., "event": "connect" | "disconnect"}``.

:func:`read_record` iterates the entries back; :func:`replay_tx` feeds the robot->client bytes
into :class:`protocol.StreamDecoder`, as the daemon's receiver would see them.
"""

from __future__ import annotations

import json
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import IO, Literal

from protocol import StreamDecoder

__all__ = [
    "RECORD_FORMAT",
    "RecordEntry",
    "RecordError",
    "RecordWriter",
    "read_record",
    "replay_tx",
]

RECORD_FORMAT = "pioneer-sim-record"
RECORD_VERSION = 1


class RecordError(ValueError):
    """A record file that cannot be read; the message names the file and the line."""


@dataclass(frozen=True, slots=True)
class RecordEntry:
    """One line of a record: bytes in one direction, or a connection event (``data`` empty)."""

    t_s: float
    wall_s: float
    dir: Literal["rx", "tx", "event"]
    data: bytes = b""
    event: str | None = None


class RecordWriter:
    """Appends record lines to a file; a context manager. Lines are flushed every ``flush_s``
    wall seconds (and on close) so a killed emulator still leaves a readable record."""

    def __init__(self, path: Path | str, *, speed: float = 1.0, seed: int = 0) -> None:
        self._path = Path(path)
        self._file: IO[str] = self._path.open("w", encoding="utf-8")
        header = {"format": RECORD_FORMAT, "version": RECORD_VERSION, "speed": speed, "seed": seed}
        self._file.write(json.dumps(header) + "\n")
        self._file.flush()
        self._last_flush_wall_s = 0.0
        self.flush_s = 0.5

    def write(self, t_s: float, wall_s: float, direction: Literal["rx", "tx"], data: bytes) -> None:
        """Record ``data`` that crossed the link in ``direction``."""
        if not data or self._file.closed:
            return
        line = {
            "t_s": round(t_s, 6),
            "wall_s": round(wall_s, 6),
            "dir": direction,
            "hex": data.hex(),
        }
        self._file.write(json.dumps(line) + "\n")
        self._maybe_flush(wall_s)

    def event(self, t_s: float, wall_s: float, what: str) -> None:
        """Record a connection event (``connect``/``disconnect``)."""
        if self._file.closed:
            return
        line = {"t_s": round(t_s, 6), "wall_s": round(wall_s, 6), "event": what}
        self._file.write(json.dumps(line) + "\n")
        self._maybe_flush(wall_s)

    def _maybe_flush(self, wall_s: float) -> None:
        if wall_s - self._last_flush_wall_s >= self.flush_s:
            self._file.flush()
            self._last_flush_wall_s = wall_s

    def close(self) -> None:
        """Flush and close the file (idempotent)."""
        if not self._file.closed:
            self._file.flush()
            self._file.close()

    def __enter__(self) -> RecordWriter:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def read_record(path: Path | str) -> Iterator[RecordEntry]:
    """Iterate the entries of a record file in order.

    Raises:
        RecordError: naming the file and line when the header is missing or a line is malformed.
    """
    p = Path(path)
    with p.open("r", encoding="utf-8") as f:
        for lineno, text in enumerate(f, start=1):
            if not text.strip():
                continue
            try:
                obj = json.loads(text)
            except json.JSONDecodeError as exc:
                raise RecordError(f"{p}: line {lineno}: not JSON ({exc.msg})") from None
            if not isinstance(obj, dict):
                raise RecordError(f"{p}: line {lineno}: expected a JSON object")
            if lineno == 1:
                if obj.get("format") != RECORD_FORMAT:
                    raise RecordError(f"{p}: line 1: not a {RECORD_FORMAT} file (no header)")
                continue
            yield _entry(p, lineno, obj)


def _entry(path: Path, lineno: int, obj: dict[str, object]) -> RecordEntry:
    try:
        t_s = float(obj["t_s"])  # type: ignore[arg-type]
        wall_s = float(obj.get("wall_s", 0.0))  # type: ignore[arg-type]
    except (KeyError, TypeError, ValueError):
        raise RecordError(f"{path}: line {lineno}: t_s/wall_s missing or not a number") from None
    if "event" in obj:
        return RecordEntry(t_s, wall_s, "event", b"", str(obj["event"]))
    direction = obj.get("dir")
    if direction not in ("rx", "tx"):
        raise RecordError(f"{path}: line {lineno}: dir must be 'rx' or 'tx', got {direction!r}")
    try:
        data = bytes.fromhex(str(obj["hex"]))
    except (KeyError, ValueError):
        raise RecordError(f"{path}: line {lineno}: hex missing or not hexadecimal") from None
    return RecordEntry(t_s, wall_s, direction, data)


def replay_tx(path: Path | str, decoder: StreamDecoder | None = None) -> list[bytes]:
    """Feed the recorded robot->client bytes, in order, into ``decoder`` (a fresh
    :class:`protocol.StreamDecoder` if not given) and return the checksum-verified bodies."""
    dec = decoder if decoder is not None else StreamDecoder()
    bodies: list[bytes] = []
    for entry in read_record(path):
        if entry.dir == "tx":
            bodies.extend(dec.feed(entry.data))
    return bodies
