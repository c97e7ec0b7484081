"""Byte transports for the robot link: asyncio TCP and serial (pyserial via
serial_asyncio_fast), behind one small `Transport` class.

The URLs that name a link are parsed in `pioneer_bridge.url` (pure); their types are imported
here because `open_tcp` and `open_serial` take them.

Received bytes are time-stamped in ``data_received`` with `time.perf_counter_ns`, as close to the
last byte's arrival as user space gets, so cycle latency starts there.

When the stream ends, asyncio (or serial_asyncio_fast) hands the OS error behind it, if any, to
``connection_lost``: a pty whose other side closed reads EIO, a TCP peer that aborted resets the
connection. `Transport.end_cause` keeps it, so the session's end reason names it.
(``error_received`` is for datagram transports only; a stream never gets it.)
"""

from __future__ import annotations

import asyncio
import contextlib
import time
from collections.abc import Awaitable, Callable
from typing import Any

import serial
import serial_asyncio_fast

# `as` re-exports the names callers that open links have imported from here; the URL
# module is their home.
from pioneer_bridge.url import TcpUrl as TcpUrl
from pioneer_bridge.url import parse_link_url as parse_link_url


class _StampingProtocol(asyncio.Protocol):
    """Queues (arrival time ns, bytes) chunks; ``None`` marks end of stream. ``lost`` is the
    error the stream ended with (None: closed cleanly, or still open)."""

    def __init__(self) -> None:
        self.queue: asyncio.Queue[tuple[int, bytes] | None] = asyncio.Queue()
        self.lost: BaseException | None = None

    def data_received(self, data: bytes) -> None:
        self.queue.put_nowait((time.perf_counter_ns(), data))

    def eof_received(self) -> bool | None:
        self.queue.put_nowait(None)
        return None

    def connection_lost(self, exc: Exception | None) -> None:
        self.lost = exc
        self.queue.put_nowait(None)


class Transport:
    """One open byte stream to the robot. Read from one task only; write from anywhere."""

    def __init__(self, transport: asyncio.BaseTransport, protocol: _StampingProtocol,
                 description: str) -> None:
        self._transport = transport
        self._protocol = protocol
        self.description = description
        self._eof = False

    async def read(self) -> tuple[int, bytes]:
        """The next chunk and its arrival time (perf_counter ns); ``(t, b"")`` at end of stream."""
        if self._eof:
            return time.perf_counter_ns(), b""
        item = await self._protocol.queue.get()
        if item is None:
            self._eof = True
            return time.perf_counter_ns(), b""
        return item

    def read_ready(self) -> list[tuple[int, bytes]]:
        """The chunks already received, without waiting; an end of stream among them is kept
        for the next `read`, which reports it."""
        chunks: list[tuple[int, bytes]] = []
        while not self._eof and not self._protocol.queue.empty():
            item = self._protocol.queue.get_nowait()
            if item is None:
                self._eof = True
                break
            chunks.append(item)
        return chunks

    def drain_pending(self) -> int:
        """Drop already received bytes (before a resync); returns how many were dropped."""
        dropped = 0
        while not self._protocol.queue.empty():
            item = self._protocol.queue.get_nowait()
            if item is None:
                self._eof = True
                break
            dropped += len(item[1])
        return dropped

    def write(self, data: bytes) -> None:
        """Queue bytes for sending (asyncio writes at once when the OS buffer has room)."""
        if self._transport.is_closing():
            raise ConnectionError(f"{self.description}: link is closed")
        assert isinstance(self._transport, asyncio.WriteTransport)
        self._transport.write(data)

    @property
    def error(self) -> BaseException | None:
        """The OS error the stream ended with; None while open or after a clean close."""
        return self._protocol.lost

    @property
    def end_cause(self) -> str:
        """Why the stream ended, for logs: the OS error behind it (e.g. ``read failed: [Errno 5]
        Input/output error``), else that the other side closed it."""
        exc = self._protocol.lost
        if exc is None:
            return "the robot side closed the link"
        return str(exc) or type(exc).__name__

    @property
    def closed(self) -> bool:
        """True once closed by either side."""
        return self._eof or self._transport.is_closing()

    async def close(self) -> None:
        """Close and let asyncio flush what it can; never raises."""
        if not self._transport.is_closing():
            self._transport.close()
        # Give the loop a turn so connection_lost runs and the fd is released.
        with contextlib.suppress(Exception):
            await asyncio.sleep(0)


async def _shielded_open(opener: Callable[[], Awaitable[Any]],
                         closer: Callable[[Any], None]) -> Any:
    """Run ``opener`` so that a cancellation while it runs still closes what it opened."""
    task = asyncio.ensure_future(opener())
    try:
        return await asyncio.shield(task)
    except asyncio.CancelledError:
        # The open may finish after we were cancelled: close its result, then re-raise.
        with contextlib.suppress(BaseException):
            closer(await task)
        raise


async def open_tcp(url: TcpUrl, timeout_s: float = 5.0) -> Transport:
    """Connect over TCP (TCP_NODELAY so single commands are not held back by Nagle)."""
    loop = asyncio.get_running_loop()

    async def opener() -> tuple[asyncio.BaseTransport, _StampingProtocol]:
        return await loop.create_connection(_StampingProtocol, url.host, url.port)

    def closer(pair: tuple[asyncio.BaseTransport, _StampingProtocol]) -> None:
        pair[0].close()

    try:
        # asyncio.timeout, not wait_for: on Python 3.11 wait_for returns the result when the
        # connection completes as the caller is cancelled, and the cancellation is lost.
        async with asyncio.timeout(timeout_s):
            transport, protocol = await _shielded_open(opener, closer)
    except TimeoutError:
        raise ConnectionError(f"{url}: connect timed out after {timeout_s} s") from None
    except OSError as exc:
        raise ConnectionError(f"{url}: {exc.strerror or exc}") from exc
    sock = transport.get_extra_info("socket")
    if sock is not None:
        import socket

        with contextlib.suppress(OSError):
            sock.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
    return Transport(transport, protocol, str(url))


async def open_serial(device: str, baud: int) -> Transport:
    """Open a serial port (or pty) raw at ``baud``; the port is closed again on any failure."""
    loop = asyncio.get_running_loop()

    def open_port() -> serial.Serial:
        return serial.Serial(device, baudrate=baud, timeout=0, exclusive=True)

    async def opener() -> serial.Serial:
        return await loop.run_in_executor(None, open_port)

    try:
        port: serial.Serial = await _shielded_open(opener, lambda p: p.close())
    except serial.SerialException as exc:
        raise ConnectionError(f"serial://{device}?baud={baud}: {exc}") from exc
    except OSError as exc:
        raise ConnectionError(f"serial://{device}?baud={baud}: {exc.strerror or exc}") from exc
    try:
        protocol = _StampingProtocol()
        transport, _ = await serial_asyncio_fast.connection_for_serial(
            loop, lambda: protocol, port)
    except BaseException:
        port.close()
        raise
    return Transport(transport, protocol, f"serial://{device}?baud={baud}")
