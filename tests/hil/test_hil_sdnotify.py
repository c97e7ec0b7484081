"""systemd notifications from the running daemon, received on a real datagram socket."""

from __future__ import annotations

import signal
import socket
import threading
import time
from pathlib import Path

import pytest
from hil_helpers import CONTROLLER, line_world, start_daemon, wait_for

pytestmark = pytest.mark.hil


class NotifySocket:
    """A fake $NOTIFY_SOCKET collecting datagrams in a thread."""

    def __init__(self, path: Path) -> None:
        self.path = path
        self.sock = socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM)
        self.sock.bind(str(path))
        self.sock.settimeout(0.1)
        self.messages: list[str] = []
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._receive, daemon=True)
        self._thread.start()

    def _receive(self) -> None:
        while not self._stop.is_set():
            try:
                self.messages.append(self.sock.recv(4096).decode())
            except TimeoutError:
                continue

    def count(self, prefix: str) -> int:
        return sum(1 for m in list(self.messages) if m.startswith(prefix))

    def close(self) -> None:
        self._stop.set()
        self._thread.join()
        self.sock.close()


def test_ready_watchdog_only_while_healthy_and_stopping(
        tmp_path: Path, sim_factory, daemons) -> None:
    world = line_world(tmp_path, length_mm=20000.0, obstacle_at_mm=15000.0)
    sim, _truth = sim_factory(world, fault="stall-after=3")  # silent after 0.3 s of wall time
    notify = NotifySocket(tmp_path / "notify.sock")
    try:
        config = tmp_path / "config.toml"
        config.write_text("[link]\nlink_lost_s = 30\n")  # stay connected to the silent robot
        daemon = start_daemon(
            ["--config", str(config), "--connect", sim.url, "--world", str(world), "--log-dir",
             str(tmp_path / "logs"), "--controller", CONTROLLER], tmp_path,
            env={"NOTIFY_SOCKET": str(notify.path), "WATCHDOG_USEC": "100000"})
        daemons.append(daemon)
        wait_for(lambda: any(e.get("event", "").startswith("stop: no fresh SIP")
                             for e in daemon.events()), 30, "the stale-SIP stop")
        assert notify.messages and notify.messages[0].startswith("READY=1")
        assert notify.count("WATCHDOG=1") >= 2  # healthy cycles before the stall
        # The stale-SIP stop is 300 ms of robot time, at least 100 ms of wall clock: a
        # scheduling hiccup before the stall can raise it too. Count from well past the
        # stall's start (0.3 s of wall time), when the robot is surely silent.
        time.sleep(0.5)
        stalled_count = notify.count("WATCHDOG=1")
        time.sleep(1.0)  # ten watchdog periods with the control loop starved of SIPs
        assert notify.count("WATCHDOG=1") == stalled_count
        daemon.proc.send_signal(signal.SIGTERM)
        assert daemon.wait(10) == 0
        wait_for(lambda: notify.count("STOPPING=1") == 1, 5, "STOPPING=1")
    finally:
        notify.close()
