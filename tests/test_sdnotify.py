"""sd_notify against a real Unix datagram socket (path and abstract names)."""

from __future__ import annotations

import os
import socket
from collections.abc import Iterator
from pathlib import Path

import pytest

from pioneer_bridge.sdnotify import Notifier, notify, watchdog_interval_s


@pytest.fixture
def manager(tmp_path: Path) -> Iterator[tuple[socket.socket, str]]:
    """A fake service manager: a bound datagram socket and its NOTIFY_SOCKET value."""
    path = tmp_path / "notify"
    if len(str(path)) > 100:  # sun_path holds 108 bytes
        pytest.skip("temporary directory path too long for a Unix socket")
    sock = socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM)
    sock.bind(str(path))
    sock.settimeout(5)
    yield sock, str(path)
    sock.close()


def _recv(sock: socket.socket) -> str:
    return sock.recv(4096).decode()


def test_ready_watchdog_status_stopping_each_one_datagram(
    manager: tuple[socket.socket, str],
) -> None:
    sock, address = manager
    n = Notifier.from_environment({"NOTIFY_SOCKET": address})
    assert n.enabled
    assert n.ready("connected to p2dx")
    assert _recv(sock) == "READY=1\nSTATUS=connected to p2dx"
    assert n.watchdog() and n.watchdog()
    assert [_recv(sock), _recv(sock)] == ["WATCHDOG=1", "WATCHDOG=1"]
    assert n.status("tracking\n42 %")
    assert _recv(sock) == "STATUS=tracking 42 %"  # a newline would start a new assignment
    assert n.stopping()
    assert _recv(sock) == "STOPPING=1"
    n.close()


def test_abstract_namespace_socket() -> None:
    name = f"pioneer-bridge-test-{os.getpid()}"
    sock = socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM)
    sock.bind(b"\0" + name.encode())
    sock.settimeout(5)
    try:
        assert notify("READY=1", {"NOTIFY_SOCKET": "@" + name})
        assert _recv(sock) == "READY=1"
    finally:
        sock.close()


def test_no_op_without_a_socket_and_false_when_the_manager_is_gone(tmp_path: Path) -> None:
    n = Notifier.from_environment({})
    assert not n.enabled and not n.ready() and not n.watchdog()
    gone = Notifier(str(tmp_path / "nobody-listens"))
    assert gone.watchdog() is False  # never raises into the control loop
    with pytest.raises(ValueError, match="NOTIFY_SOCKET"):
        Notifier("relative/path")


def test_watchdog_interval_from_the_environment() -> None:
    assert watchdog_interval_s({}) is None
    assert watchdog_interval_s({"WATCHDOG_USEC": "2000000"}) == 2.0
    mine = {"WATCHDOG_USEC": "500000", "WATCHDOG_PID": str(os.getpid())}
    assert watchdog_interval_s(mine) == 0.5
    assert (
        watchdog_interval_s({"WATCHDOG_USEC": "500000", "WATCHDOG_PID": str(os.getpid() + 1)})
        is None
    )
    with pytest.raises(ValueError, match="WATCHDOG_USEC"):
        watchdog_interval_s({"WATCHDOG_USEC": "soon"})
