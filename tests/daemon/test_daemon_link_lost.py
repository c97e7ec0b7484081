"""A lost link says why: the OS error behind the end of stream reaches the transport, the
session's end reason and the daemon's log (a pty whose other side closed, a TCP peer reset)."""

import asyncio
import json
import os
import socket
import struct
import time
from pathlib import Path
from typing import Any

from pioneer_bridge.config import Limits, Safety, StartPose
from pioneer_bridge.cycle.loop import ControlLoop
from pioneer_bridge.latency import LatencyStats
from pioneer_bridge.link import Link
from pioneer_bridge.processes import start_bridge, start_sim, stop_process
from pioneer_bridge.session import Session, SessionEnd
from pioneer_bridge.transport import TcpUrl, Transport, open_serial, open_tcp
from pioneer_bridge.url import SerialUrl
from protocol import StreamDecoder, robot_params
from protocol.handshake import RobotIdentity

CLEAN_CLOSE = "the robot side closed the link"


async def _pty_transport() -> tuple[Transport, int, str]:
    """The daemon's side of a fresh pty, opened as a serial port; the robot's side (the master
    fd) stays with the caller."""
    master, slave = os.openpty()
    device = os.ttyname(slave)
    transport = await open_serial(device, 9600)
    os.close(slave)  # the transport has its own descriptor
    return transport, master, device


def test_a_pty_whose_other_side_closed_names_the_os_error() -> None:
    async def scenario() -> tuple[bytes, bytes, Transport]:
        transport, master, _device = await _pty_transport()
        os.write(master, b"\xfa\xfb")
        _t, first = await asyncio.wait_for(transport.read(), 5)
        os.close(master)
        _t, last = await asyncio.wait_for(transport.read(), 5)
        await transport.close()
        return first, last, transport

    first, last, transport = asyncio.run(scenario())
    assert first == b"\xfa\xfb"
    assert last == b""
    assert isinstance(transport.error, OSError), transport.error
    assert transport.end_cause == str(transport.error)
    assert transport.end_cause != CLEAN_CLOSE


def test_a_tcp_peer_reset_names_the_os_error() -> None:
    async def scenario() -> Transport:
        loop = asyncio.get_running_loop()
        with socket.socket() as server:
            server.bind(("127.0.0.1", 0))
            server.listen()
            server.setblocking(False)
            transport = await open_tcp(TcpUrl("127.0.0.1", server.getsockname()[1]))
            peer, _addr = await loop.sock_accept(server)
            # Linger 0: close() aborts the connection with a RST instead of a FIN.
            peer.setsockopt(socket.SOL_SOCKET, socket.SO_LINGER, struct.pack("ii", 1, 0))
            peer.close()
            _t, data = await asyncio.wait_for(transport.read(), 5)
            assert data == b""
            await transport.close()
        return transport

    transport = asyncio.run(scenario())
    assert isinstance(transport.error, ConnectionResetError), transport.error
    assert transport.end_cause == str(transport.error)


def test_a_clean_close_says_the_robot_side_closed_it() -> None:
    async def scenario() -> Transport:
        async def serve(_r: asyncio.StreamReader, writer: asyncio.StreamWriter) -> None:
            writer.close()

        server = await asyncio.start_server(serve, "127.0.0.1", 0)
        transport = await open_tcp(TcpUrl("127.0.0.1", server.sockets[0].getsockname()[1]))
        _t, data = await asyncio.wait_for(transport.read(), 5)
        assert data == b""
        await transport.close()
        server.close()
        return transport

    transport = asyncio.run(scenario())
    assert transport.error is None
    assert transport.end_cause == CLEAN_CLOSE


def test_the_session_ends_with_the_os_error_as_its_reason() -> None:
    params = robot_params("p2de")
    loop = ControlLoop(params, start=StartPose(), limits=Limits(), safety_cfg=Safety(),
                       navigator=None)

    async def scenario() -> tuple[SessionEnd, Transport]:
        transport, master, device = await _pty_transport()
        link = Link(transport=transport, decoder=StreamDecoder(),
                    identity=RobotIdentity("sim", "Pioneer", "p2de"), config=None,
                    url=SerialUrl(device, 9600), baud=9600)
        session = Session(link, loop, link_lost_s=10.0,
                          latency=LatencyStats(), on_cycle=lambda *_: None,
                          on_event=lambda *_: None)
        running = asyncio.create_task(session.run())
        await asyncio.sleep(0.05)  # the reader is waiting for bytes
        os.close(master)
        end = await asyncio.wait_for(running, 5)
        await link.close(polite=False)
        return end, transport

    end, transport = asyncio.run(scenario())
    assert isinstance(transport.error, OSError)
    assert end == SessionEnd("lost", f"end of stream ({transport.error})")


LINE_WORLD = """\
[robot]
model = "p2de"
start = [0.0, 0.0, 0.0]

[path]
kind = "line"
from = [0.0, 0.0]
to = [5000.0, 0.0]
"""


def _events(path: Path) -> list[dict[str, Any]]:
    out = []
    for line in path.read_text(errors="replace").splitlines():
        if line.startswith("{"):
            out.append(json.loads(line))
    return out


def _wait_for_event(path: Path, prefix: str, timeout_s: float = 30.0) -> dict[str, Any]:
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        for event in _events(path):
            if str(event.get("event", "")).startswith(prefix):
                return event
        time.sleep(0.05)
    raise AssertionError(f"no {prefix!r} message within {timeout_s} s: "
                         f"{path.read_text(errors='replace')[-3000:]}")


def test_the_daemon_logs_the_os_error_when_the_emulator_dies(tmp_path: Path) -> None:
    """`pioneer-sim` on a pty, the daemon driving; the emulator is killed (its end of the pty
    closes): the daemon's "link lost" message carries the OS error, not a generic reason."""
    world = tmp_path / "line.toml"
    world.write_text(LINE_WORLD)
    config = tmp_path / "config.toml"
    config.write_text("[link]\nbackoff_initial_s = 0.1\nbackoff_max_s = 0.5\n")
    sim = start_sim(world, pty=True, stderr_path=tmp_path / "sim.stderr")
    stderr = tmp_path / "daemon.stderr"
    daemon = start_bridge(["run", "--connect", sim.url, "--world", str(world),
                           "--config", str(config), "--log-dir", str(tmp_path / "logs"),
                           "--socket", str(tmp_path / "ctl.sock")], stderr)
    try:
        _wait_for_event(stderr, "connected")
        sim.proc.kill()
        sim.stop()
        lost = _wait_for_event(stderr, "link lost")
    finally:
        stop_process(daemon)
        sim.stop()
    assert lost["event"].startswith("link lost: end of stream ("), lost
    assert CLEAN_CLOSE not in lost["event"], lost
