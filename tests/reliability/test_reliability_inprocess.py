"""Faults inside the daemon, driven in-process against real bytes.

* A control step that hangs: the daemon has no fault-injection hook, so the test runs the real
  `Daemon` in this process against a `pioneer-sim` process, with a notify socket it binds itself
  (as systemd would, ``$NOTIFY_SOCKET``), and makes one control step block. WATCHDOG=1 must stop
  for as long as the step hangs (systemd would then restart the service), while READY=1 and
  STOPPING=1 are still sent; meanwhile the emulator's own watchdog stops the robot.
* A robot that sends a checksum-valid but malformed packet (a SIP too short for its fixed
  part): a fake robot over TCP, written here from docs/p2os.md §2 and §4.
"""

from __future__ import annotations

import asyncio
import json
import socket
import threading
import time
from pathlib import Path
from typing import Any

import pytest
from reliability_helpers import (
    circle_world,
    daemon_config,
    read_truth,
    record_events,
    start_sim,
)

from pioneer_bridge.config import apply_overrides, load_config
from pioneer_bridge.cycle.loop import ControlLoop
from pioneer_bridge.daemon import Daemon
from pioneer_bridge.plan import build_plan
from pioneer_bridge.sdnotify import Notifier
from protocol import (
    Command,
    Sip,
    SonarReading,
    StreamDecoder,
    SyncReply,
    decode_command,
    encode_frame,
    encode_packet,
)

pytestmark = pytest.mark.hil

WATCHDOG_USEC = 200_000   # WatchdogSec=0.2 s: the daemon pings every 0.1 s (half, sd_notify(3))
HANG_S = 1.0              # the stalled step: five watchdog periods
HANG_AT_CYCLE = 80


class RecordingNotifier(Notifier):
    """A real notifier that also notes when each message was sent (monotonic seconds)."""

    def __init__(self, path: str) -> None:
        super().__init__(path)
        self.sent: list[tuple[float, str]] = []

    def notify(self, message: str) -> bool:
        self.sent.append((time.monotonic(), message))
        return super().notify(message)


def test_hung_control_step_stops_watchdog_pings(
    tmp_path: Path, cleanup: list[Any], monkeypatch: pytest.MonkeyPatch
) -> None:
    world = circle_world(tmp_path, pillar=False)
    sim = start_sim(tmp_path, world)
    cleanup.append(sim)

    notify_path = tmp_path / "notify.sock"
    manager = socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM)
    manager.bind(str(notify_path))
    manager.settimeout(0.05)
    received: list[str] = []
    stop_reading = threading.Event()

    def read_like_systemd() -> None:
        # A manager reads its notify socket all the time; an unread Unix datagram queue fills
        # after a few messages (net.unix.max_dgram_qlen) and then blocks the sender.
        while not stop_reading.is_set():
            try:
                received.append(manager.recv(4096).decode())
            except TimeoutError:
                continue

    reader = threading.Thread(target=read_like_systemd, daemon=True)
    reader.start()
    monkeypatch.setenv("WATCHDOG_USEC", str(WATCHDOG_USEC))
    monkeypatch.delenv("WATCHDOG_PID", raising=False)

    hang: dict[str, float] = {}
    original = ControlLoop.observe

    def stalling_step(self: ControlLoop, sip: Any, now_s: float) -> Any:
        if self.cycles == HANG_AT_CYCLE and "start" not in hang:
            hang["start"] = time.monotonic()
            time.sleep(HANG_S)  # a step that blocks the event loop, as a hung computation would
            hang["end"] = time.monotonic()
        return original(self, sip, now_s)

    monkeypatch.setattr(ControlLoop, "observe", stalling_step)
    # link_lost_s 3 s: the session survives the 1 s hang, so the pings resume in it.
    config = tmp_path / "config.toml"
    config.write_text("[link]\nlink_lost_s = 3.0\nbackoff_initial_s = 0.1\n"
                      "[controller]\nconfig = \"default\"\n")
    cfg = apply_overrides(load_config(config, explicit=True), connect=sim.url,
                          world=world, log_dir=tmp_path / "logs")
    notifier = RecordingNotifier(str(notify_path))
    daemon = Daemon(cfg, build_plan(cfg), until_done=True, notifier=notifier)
    code = asyncio.run(asyncio.wait_for(daemon.run(), 60.0))
    notifier.close()
    sim.stop()
    assert code == 0, daemon.exit_reason

    time.sleep(0.2)
    stop_reading.set()
    reader.join(2.0)
    manager.close()
    # Every message reached the (fake) manager's socket, in order.
    assert received == [m for _t, m in notifier.sent]
    kinds = [m.split("\n", 1)[0] for m in received]
    assert kinds[0] == "READY=1"
    assert kinds[-1] == "STOPPING=1"

    assert "end" in hang, "the stalled step never ran"
    pings = [t for t, m in notifier.sent if m == "WATCHDOG=1"]
    before = [t for t in pings if t <= hang["start"]]
    after = [t for t in pings if t >= hang["end"]]
    assert len(before) >= 2 and after, (len(before), len(after))
    assert not [t for t in pings if hang["start"] < t < hang["end"]]
    # The silence systemd sees is longer than WatchdogSec: it would kill and restart us.
    assert after[0] - before[-1] > WATCHDOG_USEC / 1e6

    # While the daemon hung, the emulator heard nothing and its own watchdog (2 s simulated)
    # stopped the robot: no command for more than 2 s of simulated time, robot standing.
    cmds = [e for e in record_events(sim.record) if e.kind == "cmd"]
    gaps = [(b.t_s - a.t_s, a.t_s) for a, b in zip(cmds, cmds[1:], strict=False)]
    longest, t_gap = max(gaps)
    assert longest > 2.0
    truth = read_truth(sim.truth)
    window = [s for s in truth if t_gap + 2.0 + 1.2 <= s["t_s"] <= t_gap + longest]
    assert window, "no truth samples in the stopped window"
    assert max(s["x_mm"] for s in window) - min(s["x_mm"] for s in window) < 1.0
    assert max(s["y_mm"] for s in window) - min(s["y_mm"] for s in window) < 1.0
    (tmp_path / "measured-hang.json").write_text(json.dumps({
        "pings_before": len(before), "pings_after": len(after),
        "ping_gap_s": after[0] - before[-1], "hang_s": hang["end"] - hang["start"],
        "emulator_silence_sim_s": longest}))


# ------------------------------------------------------------------ a fake robot


SIP_EVERY_S = 0.025


class FakeRobot:
    """A minimal P2OS robot on a TCP port: answers SYNC0/1/2, streams SIPs after OPEN every
    25 ms (4x real time: a loaded host's jitter is a smaller share of the period than at 10x,
    so robot time, which ends a run that makes no progress after 20 s, does not race), each
    with one front sonar reading, the ring in turn, clear to 4 m, so that no sonar goes stale,
    and injects ``bad_frame`` after ``bad_after`` SIPs. Records the commands it receives."""

    def __init__(self, bad_frame: bytes, bad_after: int = 20, sips: int = 80) -> None:
        self.bad_frame = bad_frame
        self.bad_after = bad_after
        self.sips = sips
        self.commands: list[tuple[int, int | None]] = []
        self.server = socket.create_server(("127.0.0.1", 0))
        self.port = self.server.getsockname()[1]
        self.bad_sent = False
        self.commands_at_bad = 0
        self.thread = threading.Thread(target=self._serve, daemon=True)
        self.thread.start()

    def _serve(self) -> None:
        self.server.settimeout(20.0)
        try:
            conn, _ = self.server.accept()
        except OSError:
            return
        with conn:
            dec = StreamDecoder()
            opened = False
            synced = -1  # the last SYNC step answered; after SYNC2, command 1 is OPEN
            sent = 0
            next_sip = time.monotonic()
            while sent < self.sips:
                # wake for the next SIP on time (before OPEN: for the next command)
                wait = next_sip - time.monotonic() if opened else 0.01
                conn.settimeout(min(0.01, max(0.0005, wait)))
                try:
                    data = conn.recv(4096)
                    if not data:
                        return
                except TimeoutError:
                    data = b""
                except OSError:
                    return
                for body in dec.feed(data):
                    cmd = decode_command(body)
                    self.commands.append((cmd.command, cmd.int_arg))
                    if synced < 2 and cmd.command == synced + 1:
                        synced = cmd.command
                        conn.sendall(encode_packet(
                            SyncReply(2, "fake", "Pioneer", "p2de") if synced == 2
                            else SyncReply(synced)))
                    elif synced == 2 and cmd.command == Command.OPEN:
                        opened = True
                        next_sip = time.monotonic()  # a robot owes no SIPs from before OPEN
                if opened and time.monotonic() >= next_sip:
                    next_sip += SIP_EVERY_S
                    sent += 1
                    ping = SonarReading(sent % 8, 4000)
                    frame = encode_packet(Sip(type=0x32, battery_dv=130, flags=0x01,
                                              sonar=(ping,)))
                    if sent == self.bad_after:
                        frame = self.bad_frame + frame
                        self.bad_sent = True
                        self.commands_at_bad = len(self.commands)
                    try:
                        conn.sendall(frame)
                    except OSError:
                        return

    def close(self) -> None:
        self.server.close()
        self.thread.join(5.0)


@pytest.mark.parametrize("bad_frame", [
    encode_frame(b"\x32\x00\x00"),          # a SIP cut to 2 data bytes, checksum valid
    encode_frame(b"\x90\x01\x02"),          # an ENCODER packet shorter than its 8 bytes
], ids=["short-sip", "short-encoder"])
def test_checksum_valid_malformed_packet_does_not_kill_the_daemon(
    tmp_path: Path, bad_frame: bytes
) -> None:
    """Regression: RemoteProtocolError escaped Session.run and killed the daemon before
    the fix; now the packet is dropped and the daemon keeps controlling."""
    world = circle_world(tmp_path, pillar=False)
    robot = FakeRobot(bad_frame)
    cfg = apply_overrides(load_config(daemon_config(tmp_path), explicit=True),
                          connect=f"tcp://127.0.0.1:{robot.port}", world=world,
                          log_dir=tmp_path / "logs")
    daemon = Daemon(cfg, build_plan(cfg), until_done=True)

    malformed_seen = 0

    async def run_until_robot_done() -> tuple[bool, Any]:
        nonlocal malformed_seen
        task = asyncio.create_task(daemon.run())
        while robot.thread.is_alive() and not task.done():
            await asyncio.sleep(0.02)
            counters = daemon.status_snapshot().decoder
            malformed_seen = max(malformed_seen, int(counters.get("malformed_packets", 0)))
        alive = not task.done()
        daemon.request_shutdown()
        try:
            result: Any = await asyncio.wait_for(task, 10.0)
        except Exception as exc:  # noqa: BLE001 - the bug under test: what escaped
            result = exc
        return alive, result

    alive, result = asyncio.run(run_until_robot_done())
    robot.close()
    assert robot.bad_sent
    assert alive, f"the daemon ended before the robot did: {result!r}"
    # It kept controlling after the bad packet: commands kept coming; and it counted it.
    after = robot.commands[robot.commands_at_bad:]
    assert sum(1 for c, _a in after if c == Command.VEL) > 20
    assert malformed_seen == 1


def test_a_shutdown_stops_the_daemon_even_if_one_cancellation_is_swallowed(
    tmp_path: Path
) -> None:
    """A stop requested while the link is being opened: if a library call swallows the
    cancellation (Python 3.11's wait_for did, in a suite run under load: the daemon connected,
    drove its whole path and was killed by the test's SIGKILL), the daemon cancels again."""
    world = circle_world(tmp_path, pillar=False)
    cfg = apply_overrides(load_config(daemon_config(tmp_path), explicit=True),
                          connect="tcp://127.0.0.1:9", world=world, log_dir=tmp_path / "logs")
    daemon = Daemon(cfg, build_plan(cfg))
    swallowed = 0

    async def stubborn_link_loop() -> int:
        nonlocal swallowed
        while True:
            try:
                await asyncio.sleep(3600.0)
            except asyncio.CancelledError:
                swallowed += 1
                if swallowed > 1:
                    raise

    daemon._link_loop = stubborn_link_loop  # type: ignore[method-assign]

    async def scenario() -> int | None:
        task = asyncio.create_task(daemon.run())
        await asyncio.sleep(0.1)
        daemon.request_shutdown()
        done, _ = await asyncio.wait({task}, timeout=5.0)  # a bound for a hang, not a timing
        if task not in done:
            task.cancel()
            await asyncio.gather(task, return_exceptions=True)
            return None
        return task.result()

    assert asyncio.run(scenario()) == 0, "the daemon did not stop"

    assert swallowed == 2
    assert daemon.exit_reason == "signal"
