"""pioneer-sim as a process, driven through the protocol package over TCP and a pty.

Each test starts ``python -m sim.cli`` at a fast --speed on an ephemeral port (so tests can run
in parallel), reads the ready line, and talks P2OS to it. Wall-clock waits are only upper bounds
on how long to wait for something; no test asserts a timing.
"""

from __future__ import annotations

import contextlib
import json
import os
import re
import select
import signal
import socket
import subprocess
import sys
import termios
import time
import tty
from collections.abc import Callable, Iterator
from pathlib import Path

import pytest

from protocol import (
    Command,
    ConfigPacket,
    RobotPacket,
    Sip,
    StreamDecoder,
    SyncReply,
    decode_packet,
    encode_command,
    robot_params,
)
from protocol.handshake import Handshake, HandshakeState
from sim.record import read_record, replay_tx

SPEED = 20.0  # simulated seconds per wall second
ROOT = Path(__file__).resolve().parents[2]
P2DE = robot_params("p2de")

WALL_WORLD = """
[robot]
model = "p2de"
start = [0.0, 0.0, 0.0]

[[obstacles]]
name = "wall"
kind = "wall"
from = [2010.0, -3000.0]
to = [2010.0, 3000.0]
thickness = 20.0
"""


def sim_s(wall_s: float) -> float:
    return wall_s * SPEED


def wall(sim_seconds: float) -> float:
    return sim_seconds / SPEED


class SimProcess:
    """A running ``pioneer-sim``; ``ready`` is its ready line."""

    def __init__(self, tmp_path: Path, *args: str, world: str = WALL_WORLD) -> None:
        world_file = tmp_path / "world.toml"
        world_file.write_text(world)
        self.stderr_path = tmp_path / "sim.stderr"
        self._stderr = self.stderr_path.open("w")
        self.proc = subprocess.Popen(
            [sys.executable, "-m", "sim.cli", "--world", str(world_file), "--speed", str(SPEED),
             *args],
            cwd=ROOT,
            stdout=subprocess.PIPE,
            stderr=self._stderr,
            text=True,
        )
        assert self.proc.stdout is not None
        ready, _, _ = select.select([self.proc.stdout], [], [], 20.0)
        assert ready, f"no ready line; stderr: {self.stderr_path.read_text()}"
        self.ready = self.proc.stdout.readline().strip()

    def tcp_address(self) -> tuple[str, int]:
        m = re.fullmatch(r"pioneer-sim ready tcp (127\.0\.0\.1):(\d+)", self.ready)
        assert m, self.ready
        return m.group(1), int(m.group(2))

    def terminate(self, sig: int = signal.SIGTERM) -> int:
        self.proc.send_signal(sig)
        try:
            return self.proc.wait(timeout=10)
        finally:
            self._stderr.close()

    def kill(self) -> None:
        if self.proc.poll() is None:
            self.proc.kill()
            self.proc.wait()
        self._stderr.close()


class Client:
    """A minimal P2OS client over a byte transport (socket or pty fd)."""

    def __init__(self, write: Callable[[bytes], None], read: Callable[[float], bytes]) -> None:
        self._write = write
        self._read = read  # read(timeout_s) -> bytes (b"" on timeout); raises EOFError on close
        self.decoder = StreamDecoder()

    @classmethod
    def tcp(cls, address: tuple[str, int]) -> tuple[Client, socket.socket]:
        sock = socket.create_connection(address, timeout=5.0)

        def read(timeout_s: float) -> bytes:
            sock.settimeout(max(timeout_s, 0.001))
            try:
                data = sock.recv(4096)
            except TimeoutError:
                return b""
            if not data:
                raise EOFError
            return data

        return cls(sock.sendall, read), sock

    @classmethod
    def fd(cls, fd: int) -> Client:
        def read(timeout_s: float) -> bytes:
            ready, _, _ = select.select([fd], [], [], max(timeout_s, 0.0))
            return os.read(fd, 4096) if ready else b""

        def write(data: bytes) -> None:
            os.write(fd, data)

        return cls(write, read)

    def send(self, command: int, arg: int | bytes | str | None = None) -> None:
        self._write(encode_command(command, arg))

    def packets_for(self, wall_s: float) -> list[RobotPacket]:
        """Everything received during the next ``wall_s`` seconds."""
        end = time.monotonic() + wall_s
        out: list[RobotPacket] = []
        while (left := end - time.monotonic()) > 0:
            out.extend(decode_packet(b) for b in self.decoder.feed(self._read(left)))
        return out

    def sips_for(self, wall_s: float) -> list[Sip]:
        return [p for p in self.packets_for(wall_s) if isinstance(p, Sip)]

    def handshake(self, timeout_s: float = 10.0) -> Handshake:
        hs = Handshake(step_timeout_s=0.5)
        end = time.monotonic() + timeout_s
        self._write(hs.start(time.monotonic()))
        while not hs.done and time.monotonic() < end:
            now = time.monotonic()
            deadline = hs.next_deadline() or now + 0.1
            data = self._read(min(deadline - now, 0.1))
            out = b""
            for body in self.decoder.feed(data):
                out += hs.receive_body(body, time.monotonic())
            out += hs.handle_timer(time.monotonic())
            if out:
                self._write(out)
        assert hs.state is HandshakeState.CONNECTED, hs.failure_reason
        return hs

    def wait_closed(self, timeout_s: float = 5.0) -> bool:
        end = time.monotonic() + timeout_s
        try:
            while time.monotonic() < end:
                self.decoder.feed(self._read(0.05))
        except EOFError:
            return True
        return False


@contextlib.contextmanager
def driving(sim: SimProcess, vel_mm_s: int) -> Iterator[Client]:
    """A client of ``sim`` over TCP, connected, motors on, driving at ``vel_mm_s``."""
    client, sock = Client.tcp(sim.tcp_address())
    with sock:
        client.handshake()
        client.send(Command.ENABLE, 1)
        client.send(Command.VEL, vel_mm_s)
        yield client


def x_mm(sip: Sip) -> float:
    raw = sip.x_raw & 0x7FFF
    return (raw - 0x8000 if raw > 0x4000 else raw) * P2DE.dist_conv_mm


@pytest.fixture
def tcp_sim(tmp_path: Path) -> Iterator[SimProcess]:
    sim = SimProcess(
        tmp_path,
        "--tcp",
        "127.0.0.1:0",
        "--record",
        str(tmp_path / "rec.jsonl"),
        "--truth-log",
        str(tmp_path / "truth.mcap"),
    )
    yield sim
    sim.kill()


def test_tcp_session_end_to_end(tcp_sim: SimProcess, tmp_path: Path) -> None:
    address = tcp_sim.tcp_address()
    client, sock = Client.tcp(address)
    with sock:
        hs = client.handshake()
        assert hs.identity is not None
        assert (hs.identity.name, hs.identity.robot_class, hs.identity.subclass) == (
            "pioneer-sim",
            "Pioneer",
            "p2de",
        )
        # a second client is turned away while this one is served
        with socket.create_connection(address, timeout=5.0) as other:
            other.settimeout(5.0)
            assert other.recv(100) == b""
        sips = client.sips_for(wall(1.0))
        assert sips and not sips[-1].motors_enabled
        # sonar against the wall 2000 mm ahead: sonars 3, 4 read 2000 - 166 mm
        readings = [r for s in sips for r in s.sonar if r.index in (3, 4)]
        assert readings
        for r in readings:
            assert r.range_raw * P2DE.range_conv_mm == pytest.approx(1834.0, abs=30.0)
        client.send(Command.ENABLE, 1)
        client.send(Command.VEL, 300)
        sips = client.sips_for(wall(2.0))
        assert sips[-1].motors_enabled and sips[-1].type == 0x33
        assert x_mm(sips[-1]) > 100.0
        # watchdog: silence for > 2 s of simulated time stops the drive
        sips = client.sips_for(wall(4.5))
        assert sips[-1].left_vel_raw == 0 and sips[-1].motors_enabled
        client.send(Command.CLOSE, 1)
        assert client.wait_closed()  # the server closes the link after CLOSE
    # and waits for the next client, which starts in the sync state
    client2, sock2 = Client.tcp(address)
    with sock2:
        client2.send(1)  # out of order: no reply, the robot restarts at SYNC0
        assert client2.packets_for(0.3) == []
        client2.send(0)
        assert client2.packets_for(0.3) == [SyncReply(0)]
    assert tcp_sim.terminate() == 0

    entries = list(read_record(tmp_path / "rec.jsonl"))
    assert {e.dir for e in entries} == {"rx", "tx", "event"}
    assert [e.event for e in entries if e.dir == "event"][:2] == ["connect", "disconnect"]
    bodies = replay_tx(tmp_path / "rec.jsonl")
    packets = [decode_packet(b) for b in bodies]
    assert packets[:3] == [SyncReply(0), SyncReply(1), SyncReply(2, "pioneer-sim", "Pioneer",
                                                                   "p2de")]
    assert sum(isinstance(p, Sip) for p in packets) >= len(sips)

    from mcap.reader import make_reader

    with (tmp_path / "truth.mcap").open("rb") as f:
        messages = [
            json.loads(m.data) for _, ch, m in make_reader(f).iter_messages(topics=["/sim/truth"])
        ]
    assert len(messages) > 100
    assert all(b["t_s"] > a["t_s"] for a, b in zip(messages, messages[1:], strict=False))
    assert max(m["x_mm"] for m in messages) > 100.0
    assert any(m["sonar"] for m in messages)
    assert set(messages[0]) >= {"t_s", "x_mm", "y_mm", "th_deg", "contact", "contact_obstacle"}


def test_faults_over_tcp_already_open_then_disconnect(tmp_path: Path) -> None:
    sim = SimProcess(tmp_path, "--tcp", "127.0.0.1:0", "--fault", "already-open,disconnect-after=3")
    try:
        address = sim.tcp_address()
        client, sock = Client.tcp(address)
        with sock:
            assert any(isinstance(p, Sip) for p in client.packets_for(wall(0.5)))  # streaming
            hs = client.handshake()
            assert hs.close_rounds >= 1  # recovered with CLOSE, on the same connection
            assert client.wait_closed(timeout_s=wall(3.0) + 5.0)  # dropped 3 s after OPEN
        client2, sock2 = Client.tcp(address)
        with sock2:
            client2.handshake()
            assert len(client2.sips_for(wall(4.0))) > 20  # the next session lasts
        assert sim.terminate(signal.SIGINT) == 0
    finally:
        sim.kill()


def test_noisy_link_faults_over_tcp(tmp_path: Path) -> None:
    sim = SimProcess(
        tmp_path, "--tcp", "127.0.0.1:0", "--seed", "7",
        "--fault", "corrupt=0.002,drop-sip=0.2,delay-ms=30,estop-after=2",
    )
    try:
        client, sock = Client.tcp(sim.tcp_address())
        with sock:
            client.handshake()  # retries through lost replies
            client.send(Command.ENABLE, 1)
            client.send(Command.VEL, 200)
            sips = client.sips_for(wall(1.5))
            assert sips and not sips[0].estop  # pressed 2 s after OPEN
            sips = client.sips_for(wall(10.0))
            # about 100 SIPs in 10 s; 20 % dropped and some lost to corruption
            assert 40 < len(sips) < 95
            assert sips[-1].estop and sips[-1].left_vel_raw == 0
            stats = client.decoder.stats
            assert stats.bad_checksums + stats.garbage_bytes > 0
        assert sim.terminate() == 0
    finally:
        sim.kill()


def _open_pty(path: str) -> int:
    fd = os.open(path, os.O_RDWR | os.O_NOCTTY)
    tty.setraw(fd)
    termios.tcflush(fd, termios.TCIOFLUSH)
    return fd


def test_pty_session_survives_close_and_reopen(tmp_path: Path) -> None:
    sim = SimProcess(tmp_path, "--pty")
    try:
        m = re.fullmatch(r"pioneer-sim ready pty (/dev/\S+)", sim.ready)
        assert m, sim.ready
        path = m.group(1)
        for _ in range(2):
            fd = _open_pty(path)
            try:
                client = Client.fd(fd)
                client.handshake()
                client.send(Command.ENABLE, 1)
                client.send(Command.VEL, 200)
                sips = client.sips_for(wall(1.5))
                assert sips and sips[-1].motors_enabled
            finally:
                os.close(fd)
        assert sim.terminate() == 0
    finally:
        sim.kill()


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM])
def test_signal_with_a_client_connected_exits_0_without_a_traceback(
    tmp_path: Path, sig: int
) -> None:
    sim = SimProcess(tmp_path, "--tcp", "127.0.0.1:0")
    try:
        with driving(sim, 200) as client:
            assert client.sips_for(wall(0.5))  # streaming to a connected client
            assert sim.terminate(sig) == 0
            assert client.wait_closed()  # the emulator closed the link on its way out
        err = sim.stderr_path.read_text()
        assert "Traceback" not in err and "Exception in callback" not in err, err
        assert "shutting down" in err  # the session was ended, not abandoned
    finally:
        sim.kill()


def test_baud_paces_the_link_in_simulated_time(tmp_path: Path) -> None:
    # The checks are on the emulator's record, in simulated time: with --baud the recorded time
    # of a piece is when its last byte is through the line, so each reply comes at least its
    # own wire time after the request reached the robot, and pieces never overlap on the line.
    byte_s = 10 / 9600
    sim = SimProcess(tmp_path, "--tcp", "127.0.0.1:0", "--baud", "9600",
                     "--record", str(tmp_path / "rec.jsonl"))
    try:
        client, sock = Client.tcp(sim.tcp_address())
        with sock:
            client.handshake()  # works through the paced line
            assert client.sips_for(wall(0.5))
            client.send(Command.CONFIG)
            assert any(isinstance(p, ConfigPacket) for p in client.packets_for(wall(1.0)))
        assert sim.terminate() == 0
    finally:
        sim.kill()
    entries = [e for e in read_record(tmp_path / "rec.jsonl") if e.dir in ("rx", "tx")]
    tx = [e for e in entries if e.dir == "tx"]
    for a, b in zip(tx, tx[1:], strict=False):
        assert b.t_s - a.t_s >= len(b.data) * byte_s - 1e-6  # one line: one piece at a time
    config_rx = next(e for e in entries if e.dir == "rx" and e.data[3] == Command.CONFIG)
    reply = next(e for e in tx if e.t_s > config_rx.t_s and 0x20 in _types(e.data))
    # The CONFIG packet is 162 bytes: 169 ms on a 9600-baud line.
    assert len(reply.data) > 100
    assert reply.t_s - config_rx.t_s >= len(reply.data) * byte_s - 1e-6
    sips = [e for e in tx if _types(e.data) == [0x32]]
    assert sips and all(len(e.data) * byte_s > 0.04 for e in sips)  # a SIP: 40-70 ms


def _types(data: bytes) -> list[int]:
    return [body[0] for body in StreamDecoder().feed(data)]


def test_battery_drains_over_the_link(tmp_path: Path) -> None:
    # 36 V/h is 0.1 V per 10 simulated seconds (0.5 s of wall time at --speed 20): the SIPs'
    # battery falls from 12.5 V while the session runs, and the fitted gauge's state of charge
    # with it; CONFIG has the thresholds.
    sim = SimProcess(tmp_path, "--tcp", "127.0.0.1:0", "--battery-start-v", "12.5",
                     "--battery-drain-v-per-h", "36", "--battery-low-v", "12.0",
                     "--battery-shutdown-v", "10.0", "--battery-soc")
    try:
        client, sock = Client.tcp(sim.tcp_address())
        with sock:
            client.handshake()
            sips = client.sips_for(wall(20.0))
            client.send(Command.CONFIG)
            config = next(p for p in client.packets_for(wall(1.0))
                          if isinstance(p, ConfigPacket))
            later = client.sips_for(wall(10.0))
        assert sim.terminate() == 0
    finally:
        sim.kill()
    assert sips[0].battery_dv <= 125 and later[-1].battery_dv < sips[0].battery_dv
    volts = [s.battery_dv / 10.0 for s in sips + later]
    assert all(b <= a for a, b in zip(volts, volts[1:], strict=False))  # it only drains
    socs = [s.state_of_charge_pct for s in sips + later]
    assert all(p is not None for p in socs) and socs[-1] < socs[0]  # type: ignore[operator]
    assert (config.low_battery_dv, config.shutdown_voltage_dv) == (120, 100)


def test_a_command_sent_while_the_emulator_is_not_running_reaches_the_robot_on_time(
        tmp_path: Path) -> None:
    # A host that does not schedule the emulator for a while (here: SIGSTOP) must not turn
    # into command latency: the robot's world stops meanwhile (sim.io.MAX_LATE_S), and a
    # command waiting in the socket acts as soon after the robot's last SIP as a real robot's.
    from sim.io import MAX_LATE_S

    sim = SimProcess(tmp_path, "--tcp", "127.0.0.1:0", "--record", str(tmp_path / "rec.jsonl"),
                     "--truth-log", str(tmp_path / "truth.mcap"), world=WALL_WORLD)
    try:
        with driving(sim, 300) as client:
            assert x_mm(client.sips_for(wall(1.5))[-1]) > 100.0
            sim.proc.send_signal(signal.SIGSTOP)
            try:
                client.send(Command.VEL, 0)
                time.sleep(wall(6.0))  # 6 s of robot time at 300 mm/s: into the wall at 2 m
            finally:
                sim.proc.send_signal(signal.SIGCONT)
            sips = client.sips_for(wall(2.0))
            assert sips[-1].left_vel_raw == 0 and sips[-1].right_vel_raw == 0
        assert sim.terminate() == 0
    finally:
        sim.kill()
    entries = list(read_record(tmp_path / "rec.jsonl"))
    stop_at = next(i for i, e in enumerate(entries)
                   if e.dir == "rx" and e.data == encode_command(Command.VEL, 0))
    last_sip_t = max(e.t_s for e in entries[:stop_at] if e.dir == "tx")
    sip_period_s = 0.1
    assert entries[stop_at].t_s - last_sip_t <= sip_period_s + MAX_LATE_S + 0.02
    from mcap.reader import make_reader

    with (tmp_path / "truth.mcap").open("rb") as f:
        truth = [json.loads(m.data) for _, _, m in make_reader(f).iter_messages(
            topics=["/sim/truth"])]
    assert not any(s["contact"] for s in truth)
    assert max(s["x_mm"] for s in truth) < 1000.0
    said = sim.stderr_path.read_text()
    assert "cannot keep up: simulated time slips" in said
    slipped = re.search(r"time_slipped_s=([0-9.]+)", said)
    assert slipped and float(slipped.group(1)) > 3.0, said[-1500:]
