"""The emulator's only I/O: an asyncio TCP listener or a pseudo-terminal, and the clock.

The robot server (:mod:`sim.server`) is a pure state machine with time passed in. This module
maps wall time to simulated time (``--speed K``: simulated time runs K times wall time), feeds
received bytes in, writes what the server produces, and sleeps until the server's next
deadline.

* TCP (default 127.0.0.1:8101, the ARIA/MobileSim port, docs/p2os.md §2.4): one client at a time; a
  second client that connects while one is served is closed at once. When the client closes,
  or the server asks to drop the link (CLOSE, the disconnect fault), the connection is closed
  and the next client is awaited. Port 0 binds an ephemeral port; the ready line gives it.
* pty: ``os.openpty`` in raw mode; the slave path is printed so a serial client opens it like
  /dev/ttyUSB0. We keep only the master: while no client has the slave open, reads on the
  master fail with EIO and we send nothing; a probe notices when a client opens it (a session
  begins) and an EIO when it closes (the session ends), so clients may close and reopen it.
"""

from __future__ import annotations

import asyncio
import concurrent.futures
import contextlib
import errno
import ipaddress
import os
import signal
import time
import tty
from collections.abc import Callable
from typing import Protocol

import structlog

from sim.record import RecordWriter
from sim.wire import WirePacer

__all__ = ["LinkServer", "SimClock", "SimIO", "is_loopback_host", "parse_tcp_address"]

log = structlog.get_logger("pioneer-sim")

# A client that stops reading: beyond this many unsent bytes we drop output (a serial line
# with nobody listening loses bytes too) rather than grow memory without bound.
MAX_WRITE_BUFFER_BYTES = 1 << 20
PTY_PROBE_S = 0.02
# How far past its deadline (simulated seconds) the emulator may find itself before simulated
# time slips. A process that the host did not schedule for a while would otherwise run the
# robot on through the lost time on its last command and act on the bytes waiting in its
# socket only then: a command latency of the emulator's host, which no robot has (its
# firmware runs in real time). Beyond this, the robot's world stops for as long as the
# emulator was away, and commands reach it no later than a real robot's would.
MAX_LATE_S = 0.1
READ_SIZE = 4096
SHUTDOWN_WAIT_S = 2.0  # wall seconds a client handler gets to finish when the emulator stops


class LinkServer(Protocol):
    """What the I/O layer needs from the robot server (see :class:`sim.server.RobotServer`)."""

    def connect(self, now: float) -> None:
        """A client connected at simulated time ``now``."""

    def disconnect(self, now: float) -> None:
        """The client went away."""

    def receive_bytes(self, data: bytes, now: float) -> None:
        """Bytes arrived from the client."""

    def advance(self, now: float) -> bytes:
        """Run the robot up to ``now`` and return the bytes to send."""
        ...

    def next_deadline(self) -> float:
        """Simulated time at which :meth:`advance` should be called next."""
        ...

    @property
    def close_requested(self) -> bool:
        """True when the server wants the link dropped (CLOSE or the disconnect fault)."""
        ...


class SimClock:
    """Simulated seconds = ``speed`` x wall seconds since construction."""

    def __init__(self, speed: float, time_fn: Callable[[], float] = time.monotonic) -> None:
        if not speed > 0.0:
            raise ValueError(f"speed must be > 0, got {speed}")
        self.speed = speed
        self._time_fn = time_fn
        self._t0 = time_fn()

    def wall_s(self) -> float:
        """Wall seconds since start."""
        return self._time_fn() - self._t0

    def now(self) -> float:
        """Simulated seconds since start."""
        return (self._time_fn() - self._t0) * self.speed

    def slip(self, sim_s: float) -> None:
        """Set simulated time back by ``sim_s``: the simulation runs slower than ``speed``
        from here on (used when the machine cannot keep up)."""
        self._t0 += sim_s / self.speed

    def wall_until(self, sim_t: float) -> float:
        """Wall seconds from now until simulated time ``sim_t`` (negative if past)."""
        return sim_t / self.speed - self.wall_s()


def parse_tcp_address(text: str) -> tuple[str, int]:
    """Parse ``HOST:PORT`` (or ``:PORT`` or ``PORT``) into ``(host, port)``; host defaults to
    127.0.0.1. Raises ValueError naming the bad part."""
    host, sep, port_text = text.rpartition(":")
    if not sep:
        host, port_text = "", text
    host = host.strip("[]") or "127.0.0.1"
    try:
        port = int(port_text)
    except ValueError:
        raise ValueError(f"--tcp {text!r}: port {port_text!r} is not a number") from None
    if not 0 <= port <= 65535:
        raise ValueError(f"--tcp {text!r}: port {port} is outside 0..65535")
    return host, port


def is_loopback_host(host: str) -> bool:
    """Whether a bound address (an IP literal, as ``getsockname`` gives it) is loopback-only.

    Anything that is not a loopback literal (``0.0.0.0``, ``::``, a LAN address) lets other
    machines connect and drive the robot, and gets a warning.
    """
    try:
        return ipaddress.ip_address(host.split("%", 1)[0]).is_loopback
    except ValueError:
        return host == "localhost"


class _Link(Protocol):
    def send(self, data: bytes) -> None: ...

    def close(self) -> None: ...


class _TcpLink:
    def __init__(self, writer: asyncio.StreamWriter) -> None:
        self.writer = writer
        self.dropped_bytes = 0

    def send(self, data: bytes) -> None:
        if self.writer.is_closing():
            return
        if self.writer.transport.get_write_buffer_size() > MAX_WRITE_BUFFER_BYTES:
            self.dropped_bytes += len(data)
            return
        self.writer.write(data)

    def close(self) -> None:
        if not self.writer.is_closing():
            self.writer.close()


class _PtyLink:
    def __init__(self, fd: int, on_hangup: Callable[[], None]) -> None:
        self.fd = fd
        self.on_hangup = on_hangup
        self.dropped_bytes = 0

    def send(self, data: bytes) -> None:
        try:
            n = os.write(self.fd, data)
        except BlockingIOError:
            n = 0
        except OSError as exc:
            if exc.errno == errno.EIO:
                self.on_hangup()
                return
            raise
        self.dropped_bytes += len(data) - n

    def close(self) -> None:
        """Nothing to do: the master stays open for the next client."""


class SimIO:
    """Runs a :class:`LinkServer` over TCP or a pty until SIGINT/SIGTERM (or :meth:`stop`)."""

    def __init__(
        self,
        server: LinkServer,
        clock: SimClock,
        *,
        ready: Callable[[str], None],
        record: RecordWriter | None = None,
        baud: int | None = None,
        lead_s: float = 0.01,
        precise_below_s: float = 0.02,
    ) -> None:
        self.server = server
        self.clock = clock
        self._ready = ready
        self._record = record
        # --baud: each direction of the link is a serial line of that rate (sim.wire), in
        # simulated time, so --speed K runs the wire K times faster too.
        self._tx_wire = WirePacer(baud) if baud else None
        self._rx_wire = WirePacer(baud) if baud else None
        self._warned_wire = False
        self._lead_s = lead_s
        self._precise_below_s = precise_below_s
        self._timer = concurrent.futures.ThreadPoolExecutor(1, thread_name_prefix="sim-timer")
        self._link: _Link | None = None
        self._wake: asyncio.Future[None] | None = None
        self._stop = asyncio.Event()
        self._client_tasks: set[asyncio.Task[None]] = set()
        self.connections = 0
        self._warned_behind = False
        self._advanced_to = 0.0
        self._due: float | None = None  # the deadline the pump last slept for
        self.slips = 0  # how often simulated time slipped (MAX_LATE_S), and by how much
        self.slipped_s = 0.0

    # -- shared machinery -------------------------------------------------------------------

    def stop(self) -> None:
        """Ask :meth:`run_tcp`/:meth:`run_pty` to return."""
        self._stop.set()

    def _kick(self) -> None:
        if self._wake is not None and not self._wake.done():
            self._wake.set_result(None)

    def _sim_now(self) -> float:
        """The simulated time to run the server to (every server call goes through here)."""
        now = self.clock.now()
        if self._due is not None:
            late = now - max(self._due, self._advanced_to)
            if late > MAX_LATE_S:
                # The host kept the emulator from running at --speed (MAX_LATE_S).
                self.clock.slip(late - MAX_LATE_S)
                self.slips += 1
                self.slipped_s += late - MAX_LATE_S
                now = self.clock.now()
                if not self._warned_behind:
                    self._warned_behind = True
                    log.warning("cannot keep up: simulated time slips", speed=self.clock.speed,
                                late_s=round(late, 3))
        self._advanced_to = max(self._advanced_to, now)
        return now

    def _tick(self) -> None:
        now = self._sim_now()
        if self._rx_wire is not None:
            # Client bytes reach the robot when their last bit is through the line.
            for t, data in self._rx_wire.pop(now):
                self._deliver_rx(data, t)
        out = self.server.advance(now)
        link = self._link
        pieces = [(now, out)] if out else []
        if self._tx_wire is not None:
            if out and not self._tx_wire.push(out, now) and not self._warned_wire:
                self._warned_wire = True
                log.warning("the robot sends more than the --baud line carries: bytes dropped",
                            baud=self._tx_wire.baud)
            pieces = self._tx_wire.pop(now)
        if link is not None:
            for t, data in pieces:
                if self._record is not None:
                    self._record.write(t, self.clock.wall_s(), "tx", data)
                link.send(data)
        if link is not None and self._link is link and self.server.close_requested:
            self._end_session("server closed the link")
            if isinstance(link, _PtyLink):
                # A serial robot cannot hang up: the line stays, a new session starts on it
                # (in the sync state), and the client simply stops hearing SIPs.
                self._begin_session(link)
            else:
                link.close()

    def _clear_wires(self) -> None:
        for wire in (self._tx_wire, self._rx_wire):
            if wire is not None:
                wire.clear()

    def _begin_session(self, link: _Link) -> None:
        now = self._sim_now()
        self._clear_wires()
        self._link = link
        self.connections += 1
        if self._record is not None:
            self._record.event(now, self.clock.wall_s(), "connect")
        self.server.connect(now)
        log.info("client connected", t_s=round(now, 3), n=self.connections)
        self._tick()
        self._kick()

    def _end_session(self, why: str) -> None:
        if self._link is None:
            return
        now = self._sim_now()
        self._link = None
        self._clear_wires()
        self.server.disconnect(now)
        if self._record is not None:
            self._record.event(now, self.clock.wall_s(), "disconnect")
        stats = getattr(self.server, "stats", None)
        log.info("client disconnected", t_s=round(now, 3), why=why, stats=str(stats),
                 time_slips=self.slips, time_slipped_s=round(self.slipped_s, 3))
        self._kick()

    def _on_rx(self, data: bytes) -> None:
        now = self._sim_now()
        if self._rx_wire is not None:
            self._rx_wire.push(data, now)  # delivered by _tick once through the line
        else:
            self._deliver_rx(data, now)
        self._tick()
        self._kick()

    def _deliver_rx(self, data: bytes, t: float) -> None:
        if self._record is not None:
            self._record.write(t, self.clock.wall_s(), "rx", data)
        self.server.receive_bytes(data, t)

    def _next_deadline(self) -> float:
        deadline = self.server.next_deadline()
        for wire in (self._tx_wire, self._rx_wire):
            due = wire.next_deadline() if wire is not None else None
            if due is not None:
                deadline = min(deadline, due)
        return deadline

    async def _pump(self) -> None:
        """Call the server's advance at its deadlines.

        Each deadline is approached in two wakes: ``lead_s`` (simulated) before it, to run
        the physics up to there, then at the deadline, so that only the last step is left to
        compute when a SIP is due and it leaves on time.
        """
        while True:
            self._tick()
            deadline = self._next_deadline()
            self._due = deadline
            early = deadline - self._lead_s
            if self.clock.now() < early:
                await self._sleep_until(early)
            else:
                await self._sleep_until(deadline)

    async def _sleep_until(self, sim_t: float) -> None:
        wait_s = self.clock.wall_until(sim_t)
        if wait_s <= 0.0:
            await asyncio.sleep(0)
            return
        loop = asyncio.get_running_loop()
        if wait_s < self._precise_below_s:
            # The event loop's timers have ~1 ms granularity, a large share of a SIP period at
            # high --speed; a thread's sleep is precise to tens of microseconds and wakes the
            # loop through its self-pipe. The loop keeps serving input meanwhile. (Busy-waiting
            # the last fraction of a millisecond was tried: no measurable gain on a shared
            # two-core machine, for a sizeable CPU cost.)
            await loop.run_in_executor(self._timer, time.sleep, wait_s)
            return
        fut: asyncio.Future[None] = loop.create_future()
        self._wake = fut
        handle = loop.call_later(wait_s, _resolve, fut)
        try:
            await fut  # or earlier, when a client comes or bytes arrive (_kick)
        finally:
            handle.cancel()
            self._wake = None

    def _install_signal_handlers(self) -> None:
        # Simulated time starts now (start-up is not simulated), and the handlers go in before
        # the ready line: a client that saw it may rely on SIGTERM giving exit 0.
        self.clock.slip(self.clock.now() - self._advanced_to)
        loop = asyncio.get_running_loop()
        for sig in (signal.SIGINT, signal.SIGTERM):
            loop.add_signal_handler(sig, self._stop.set)

    async def _run(self, serve: Callable[[], asyncio.Future[None] | asyncio.Task[None]]) -> int:
        loop = asyncio.get_running_loop()
        pump = asyncio.create_task(self._pump())
        serving = serve()
        try:
            stop_wait = asyncio.create_task(self._stop.wait())
            done, _ = await asyncio.wait({pump, stop_wait}, return_when=asyncio.FIRST_COMPLETED)
            if pump in done:
                pump.result()  # re-raise a crash of the pump
        finally:
            # Run the robot up to the moment of exit, so the truth log covers it.
            self.server.advance(self._sim_now())
            for task in (pump, serving):
                task.cancel()
            for task in (pump, serving):
                with contextlib.suppress(asyncio.CancelledError):
                    await task
            for sig in (signal.SIGINT, signal.SIGTERM):
                loop.remove_signal_handler(sig)
            self._timer.shutdown(wait=False)
        return 0

    # -- TCP --------------------------------------------------------------------------------

    async def run_tcp(self, host: str, port: int) -> int:
        """Listen on ``host:port`` and serve one client at a time; returns 0 when stopped."""
        self._install_signal_handlers()
        listener = await asyncio.start_server(self._on_tcp_client, host, port)
        # Bound before anything says "ready": a busy port raises OSError here, and the caller
        # reports it instead of a ready line.
        bound = listener.sockets[0].getsockname()
        shown = f"[{bound[0]}]" if ":" in bound[0] else bound[0]  # IPv6 in brackets
        if not is_loopback_host(bound[0]):
            log.warning(
                "listening on a non-loopback address: other machines can connect and drive "
                "this robot (use 127.0.0.1 unless that is meant)",
                host=bound[0],
                port=bound[1],
            )
        self._ready(f"pioneer-sim ready tcp {shown}:{bound[1]}")
        log.info("listening", host=bound[0], port=bound[1], speed=self.clock.speed)

        async def serve() -> None:
            async with listener:
                await listener.serve_forever()

        try:
            return await self._run(lambda: asyncio.ensure_future(serve()))
        finally:
            listener.close()
            if self._link is not None:
                link = self._link
                self._end_session("shutting down")
                link.close()
            # Let each client handler see its connection closed and return by itself. A
            # handler cancelled by asyncio.run's clean-up instead makes the streams module's
            # done-callback (Python 3.11) print a CancelledError traceback on Ctrl-C.
            if self._client_tasks:
                await asyncio.wait(set(self._client_tasks), timeout=SHUTDOWN_WAIT_S)

    async def _on_tcp_client(
        self, reader: asyncio.StreamReader, writer: asyncio.StreamWriter
    ) -> None:
        if self._link is not None or self._stop.is_set():
            if not self._stop.is_set():
                peer = str(writer.get_extra_info("peername"))
                log.warning("refused a second client", peer=peer)
            writer.close()
            return
        task = asyncio.current_task()
        if task is not None:
            self._client_tasks.add(task)
            task.add_done_callback(self._client_tasks.discard)
        link = _TcpLink(writer)
        self._begin_session(link)
        why = "client closed"
        try:
            while self._link is link:
                data = await reader.read(READ_SIZE)
                if not data:
                    break
                if self._link is link:
                    self._on_rx(data)
        except (ConnectionError, OSError) as exc:
            why = f"connection error: {exc}"
        finally:
            if self._link is link:
                self._end_session(why)
            link.close()
            with contextlib.suppress(ConnectionError, OSError):
                await writer.wait_closed()

    # -- pty --------------------------------------------------------------------------------

    async def run_pty(self) -> int:
        """Open a raw pty, announce its slave path and serve whoever opens it."""
        self._install_signal_handlers()
        master, slave = os.openpty()
        tty.setraw(slave)
        path = os.ttyname(slave)
        # Keep only the master: an EIO on it then tells us no client has the slave open.
        os.close(slave)
        os.set_blocking(master, False)
        self._ready(f"pioneer-sim ready pty {path}")
        log.info("pty open", path=path, speed=self.clock.speed)
        loop = asyncio.get_running_loop()
        reading = False

        def hangup() -> None:
            nonlocal reading
            if reading:
                loop.remove_reader(master)
                reading = False
            self._end_session("pty closed by the client")

        link = _PtyLink(master, hangup)

        def read_master() -> bytes | None:
            """Bytes read (maybe empty), or None if no client has the slave open."""
            try:
                return os.read(master, READ_SIZE)
            except BlockingIOError:
                return b""
            except OSError as exc:
                if exc.errno == errno.EIO:
                    return None
                raise

        def on_readable() -> None:
            data = read_master()
            if data is None:
                hangup()
            elif data:
                self._on_rx(data)

        async def probe() -> None:
            nonlocal reading
            while True:
                if not reading:
                    data = read_master()
                    if data is not None:
                        self._begin_session(link)
                        loop.add_reader(master, on_readable)
                        reading = True
                        if data:
                            self._on_rx(data)
                await asyncio.sleep(PTY_PROBE_S)

        try:
            return await self._run(lambda: asyncio.ensure_future(probe()))
        finally:
            if reading:
                loop.remove_reader(master)
            self._end_session("shutting down")
            os.close(master)


def _resolve(fut: asyncio.Future[None]) -> None:
    if not fut.done():
        fut.set_result(None)
