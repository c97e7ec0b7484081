"""One connected session: the link's single reader task, running the control loop on its SIPs.

The reader waits for bytes with a deadline. Every chunk is time-stamped on arrival
(`pioneer_bridge.transport`), and all the chunks at hand are decoded before a cycle runs: the
newest SIP among them runs one `ControlLoop` cycle whose commands are written at once; the
latency from arrival to write is measured there. The SIPs before it run no cycle and are
counted (``overtaken_sips``): they queued because the daemon fell behind (a host stall, or
cycles longer than the SIP period, as against an emulator at 10x), and a cycle on each in turn
would drive the robot on data older with every cycle. Their odometry and sonar readings are
still taken in (`ControlLoop.overtaken`), so no reading is lost; the robot clock counts them as
received, and the safety envelope counts the periods they stood for as the host's stall (the
last command stayed in force that much longer). When no SIP comes:

- after ``sip_stale_s`` (300 ms of robot time, at least 100 ms of host time:
  `ControlLoop.sip_stale_host_s`) the robot is told to stop (VEL 0, RVEL 0), once;
- after ``link_lost_s`` the session ends as "link lost".

End of stream and a 0xFF/0xFE reset packet (docs/p2os.md §5.3) end it the same way: every failure is
one path (`SessionEnd`), handled by the daemon's reconnect loop.
"""

from __future__ import annotations

import asyncio
import time
from collections.abc import Callable
from dataclasses import dataclass

from pioneer_bridge.cycle.loop import ControlLoop, CycleOutput
from pioneer_bridge.latency import LatencyStats
from pioneer_bridge.link import Link
from protocol import ConfigPacket, ProtocolError, ResetPacket, RobotPacket, Sip, decode_packet


@dataclass(frozen=True, slots=True)
class SessionEnd:
    """Why a session ended: ``lost`` (reconnect), ``done`` (path completed, until-done) or
    ``ended`` (until-done: the run cannot be completed, e.g. e-stop pressed, robot stuck)."""

    kind: str
    reason: str


#: Called after each cycle's bytes are written: (output, latency_ms, arrival wall-clock ns).
CycleSink = Callable[[CycleOutput, float, int], None]
#: Called for state changes that have no cycle: (level, message).
EventSink = Callable[[str, str], None]


class Session:
    """Run the control loop on one open `Link` until it fails or the path is done."""

    def __init__(self, link: Link, loop: ControlLoop, *, link_lost_s: float,
                 latency: LatencyStats, on_cycle: CycleSink, on_event: EventSink,
                 end_when_done: bool = False) -> None:
        self.link = link
        self.loop = loop
        self.link_lost_s = link_lost_s
        self.latency = latency
        self.on_cycle = on_cycle
        self.on_event = on_event
        self.end_when_done = end_when_done
        self.sips = 0
        #: SIPs that ran no cycle, a newer one having arrived before their turn (taken in only).
        self.overtaken_sips = 0
        self.malformed_packets = 0
        self.config: ConfigPacket | None = link.config
        # perf_counter_ns -> wall-clock ns, for the MCAP log_time of each SIP's arrival.
        self._wall_offset_ns = time.time_ns() - time.perf_counter_ns()
        self._last_sip_s = time.monotonic()
        self._end: SessionEnd | None = None
        self._stall_told_s = 0.0  # the host's stall last told of (`_tell_stall`)

    async def run(self) -> SessionEnd:
        """Read until the link fails (returns ``lost``) or the path is done (``done``)."""
        transport = self.link.transport
        decoder = self.link.decoder
        stale_sent = False
        self._last_sip_s = time.monotonic()  # the handshake just heard from the robot
        self.loop.session_started(self._last_sip_s)
        # Frames that arrived with the handshake's tail.
        end = self._handle_frames([(time.perf_counter_ns(), body)
                                   for body in self.link.pending_bodies])
        if end is not None:
            return end
        while True:
            quiet_s = time.monotonic() - self._last_sip_s
            if quiet_s >= self.link_lost_s:
                return SessionEnd("lost", f"no SIP for {quiet_s:.1f} s")
            quiet = self.loop.on_quiet(time.monotonic())
            if quiet is not None:
                stop, commands = quiet
                self._write(commands)
                stale_sent = True
                self.on_event("warning", f"stop: {stop}")
            deadline_s = (self._last_sip_s + self.link_lost_s if stale_sent
                          else self.loop.quiet_deadline_s)
            try:
                async with asyncio.timeout(max(0.0, deadline_s - time.monotonic())):
                    arrival_ns, data = await transport.read()
            except TimeoutError:
                continue
            if not data:
                return SessionEnd("lost", f"end of stream ({transport.end_cause})")
            sips_before = self.sips
            frames = [(chunk_ns, body)
                      for chunk_ns, chunk in [(arrival_ns, data), *transport.read_ready()]
                      for body in decoder.feed(chunk, time.monotonic())]
            end = self._handle_frames(frames)
            if end is not None:
                return end
            if stale_sent and self.sips > sips_before:
                stale_sent = False
                self.on_event("info", "SIPs flowing again")

    def request_end(self, end: SessionEnd) -> None:
        """End the session after the current cycle (e.g. an e-stop in an until-done run)."""
        self._end = end

    def _handle_frames(self, frames: list[tuple[int, bytes]]) -> SessionEnd | None:
        """Handle the frames at hand (arrival ns, body) in order; of their SIPs only the newest
        runs a cycle."""
        packets: list[tuple[int, RobotPacket]] = []
        for arrival_ns, body in frames:
            try:
                packets.append((arrival_ns, decode_packet(body)))
            except ProtocolError:
                # Checksum-valid but malformed (e.g. a SIP shorter than its fixed part): drop
                # it and count it, like a bad checksum (docs/p2os.md §8).
                self.malformed_packets += 1
        newest_sip = max((i for i, (_ns, p) in enumerate(packets) if isinstance(p, Sip)),
                         default=-1)
        # One time for the frames at hand: the readings of the SIPs the newest overtook come in
        # its cycle, stamped as its own are (their age is 0 there, as the run log's readers
        # expect of a reading new in a cycle).
        now_s = time.monotonic()
        for i, (arrival_ns, packet) in enumerate(packets):
            if isinstance(packet, Sip) and i < newest_sip:
                self.overtaken_sips += 1
                self.loop.overtaken(packet, now_s)
                continue
            end = self._handle(packet, arrival_ns, now_s)
            if end is not None:
                return end
        return None

    def _handle(self, packet: RobotPacket, arrival_ns: int, now_s: float) -> SessionEnd | None:
        if isinstance(packet, Sip):
            self._last_sip_s = now_s
            self.sips += 1
            out = self.loop.on_sip(packet, now_s)
            if out.commands:
                self._write(out.commands)
            latency_ms = self.latency.add_s(max(0, time.perf_counter_ns() - arrival_ns) / 1e9)
            self.loop.note_latency(latency_ms / 1000.0)
            self.on_cycle(out, latency_ms, arrival_ns + self._wall_offset_ns)
            self._tell_stall()
            if self.end_when_done and out.mode == "done":
                return SessionEnd("done", "path completed")
            if self._end is not None:
                return self._end
        elif isinstance(packet, ResetPacket):
            return SessionEnd("lost", f"robot reset (packet 0x{packet.type:02X})")
        elif isinstance(packet, ConfigPacket):
            self.config = packet
        return None

    def _tell_stall(self) -> None:
        """Warn when the host's stall (`RobotClock.host_stall_s`) reaches a new height: the
        daemon fell behind its robot, and the envelope now checks each command longer. (After
        a reconnect the clock still holds the stalls of the last 30 s, and the new session
        tells of them once.)"""
        clock = self.loop.clock
        stall_s = clock.host_stall_s
        if stall_s > self._stall_told_s:
            sips = round(stall_s / clock.period_s)
            self.on_event("warning",
                          f"the daemon fell behind: {sips} SIP{'' if sips == 1 else 's'}"
                          f" ({stall_s:.1f} s of robot"
                          f" time) went by without a cycle; each command is checked"
                          f" {stall_s:.1f} s longer until {clock.stall_memory_s:g} s pass"
                          " without such a stall")
        self._stall_told_s = stall_s

    def _write(self, data: bytes) -> None:
        # A failed write is logged by the link; the reader sees the end of stream next and
        # ends the session with the cause.
        self.link.send(data)
