"""Connecting fully succeeds or cleans up: a silent peer, a failed handshake, a cancellation."""

import asyncio

import pytest

from pioneer_bridge.config import Limits
from pioneer_bridge.link import ConnectOptions, HandshakeFailed, connect
from pioneer_bridge.transport import TcpUrl

SILENT_PEER = tuple[asyncio.AbstractServer, int, asyncio.Event, asyncio.Future[bytes]]


async def _silent_peer() -> SILENT_PEER:
    """A TCP peer that reads and never answers: ``first`` is set when bytes arrive, the future
    gets everything it read once the client closes."""
    loop = asyncio.get_running_loop()
    first = asyncio.Event()
    received: asyncio.Future[bytes] = loop.create_future()

    async def serve(reader: asyncio.StreamReader, writer: asyncio.StreamWriter) -> None:
        data = await reader.read(1)
        first.set()
        data += await reader.read()  # until the client closes
        if not received.done():
            received.set_result(data)
        writer.close()

    server = await asyncio.start_server(serve, "127.0.0.1", 0)
    port = server.sockets[0].getsockname()[1]
    return server, port, first, received


def test_failed_handshake_closes_the_connection() -> None:
    async def scenario() -> bytes:
        server, port, _first, received = await _silent_peer()
        opts = ConnectOptions(step_timeout_s=0.02, give_up_after_misses=1)
        with pytest.raises(HandshakeFailed, match="no reply to SYNC0"):
            await connect(TcpUrl("127.0.0.1", port), Limits(), opts)
        data = await asyncio.wait_for(received, 5)
        server.close()
        return data

    data = asyncio.run(scenario())
    assert data.startswith(b"\xfa\xfb\x03\x00\x00\x00")  # SYNC0 was sent, then EOF


def test_cancelled_connect_closes_the_connection() -> None:
    async def scenario() -> bytes:
        server, port, first, received = await _silent_peer()
        task = asyncio.create_task(connect(TcpUrl("127.0.0.1", port), Limits(),
                                           ConnectOptions(step_timeout_s=10.0)))
        await asyncio.wait_for(first.wait(), 5)  # SYNC0 is out; the echo is awaited
        task.cancel()
        with pytest.raises(asyncio.CancelledError):
            await task
        data = await asyncio.wait_for(received, 5)
        server.close()
        return data

    assert asyncio.run(scenario()).startswith(b"\xfa\xfb")


def test_nothing_listening_is_a_connection_error() -> None:
    async def scenario() -> None:
        server = await asyncio.start_server(lambda r, w: None, "127.0.0.1", 0)
        port = server.sockets[0].getsockname()[1]
        server.close()
        await server.wait_closed()
        with pytest.raises(ConnectionError, match=f"127.0.0.1:{port}"):
            await connect(TcpUrl("127.0.0.1", port), Limits())

    asyncio.run(scenario())


def test_a_cancellation_as_the_tcp_connection_completes_is_not_lost() -> None:
    """Cancelled at every step of the event loop through the open, the open raises
    CancelledError whenever the cancellation came before it returned (Python 3.11's wait_for
    returned the transport instead when the connection completed in the same step: a daemon
    told to stop during start-up then ran on)."""
    from pioneer_bridge.transport import open_tcp

    async def scenario() -> tuple[int, int]:
        server = await asyncio.start_server(lambda r, w: None, "127.0.0.1", 0)
        url = TcpUrl("127.0.0.1", server.sockets[0].getsockname()[1])
        lost = cancelled = 0
        for steps in range(12):
            for _ in range(10):
                task = asyncio.create_task(open_tcp(url))
                for _ in range(steps):
                    await asyncio.sleep(0)
                if task.done():
                    await (await task).close()
                    continue
                task.cancel()
                try:
                    transport = await task
                except asyncio.CancelledError:
                    cancelled += 1
                else:
                    lost += 1
                    await transport.close()
        server.close()
        return lost, cancelled

    lost, cancelled = asyncio.run(scenario())
    assert cancelled > 0
    assert lost == 0
