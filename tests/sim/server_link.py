"""A test client for the pure robot server: bytes in and out in simulated time, no I/O.

Shared by test_server.py and test_server_faults.py (tests/sim is on sys.path under pytest).
"""

from __future__ import annotations

import math
from pathlib import Path

from protocol import Command, RobotPacket, Sip, StreamDecoder, decode_packet, encode_command
from sim.robot import SimRobot
from sim.server import RobotServer, ServerConfig
from sim.world import load_world

EMPTY_WORLD = """
[robot]
model = "p2de"
start = [0.0, 0.0, 0.0]
"""


class Link:
    """A client talking to a RobotServer in simulated time, without any I/O."""

    def __init__(self, server: RobotServer) -> None:
        self.server = server
        self.decoder = StreamDecoder()
        self.t = 0.0
        self.packets: list[tuple[float, RobotPacket]] = []

    def _collect(self) -> list[RobotPacket]:
        out = [decode_packet(b) for b in self.decoder.feed(self.server.advance(self.t))]
        self.packets.extend((self.t, p) for p in out)
        return out

    def connect(self) -> None:
        self.server.connect(self.t)

    def send(self, command: int, arg: int | bytes | str | None = None) -> list[RobotPacket]:
        return self.send_raw(encode_command(command, arg))

    def send_raw(self, data: bytes) -> list[RobotPacket]:
        self.server.receive_bytes(data, self.t)
        return self._collect()

    def run(self, seconds: float, pulse_s: float | None = 0.5) -> list[RobotPacket]:
        """Advance ``seconds`` following the server's deadlines, sending PULSE every pulse_s."""
        end = self.t + seconds
        out: list[RobotPacket] = []
        next_pulse = self.t + pulse_s if pulse_s else math.inf
        while self.t < end - 1e-9:
            self.t = min(end, self.server.next_deadline(), next_pulse)
            if self.t >= next_pulse - 1e-9:
                self.server.receive_bytes(encode_command(Command.PULSE), self.t)
                next_pulse += pulse_s or math.inf
            out.extend(self._collect())
        return out

    @staticmethod
    def sips(packets: list[RobotPacket]) -> list[Sip]:
        return [p for p in packets if isinstance(p, Sip)]

    def open(self) -> None:
        self.connect()
        for k in (0, 1, 2):
            assert self.send(k), f"no reply to SYNC{k}"
        self.send(Command.OPEN, 1)


def make_server(tmp_path: Path, text: str = EMPTY_WORLD, *, robot_seed: int = 1,
                **config: object) -> RobotServer:
    """A server over a fresh SimRobot (front ring of 8 sonars) in the world ``text``."""
    world_file = tmp_path / "world.toml"
    world_file.write_text(text)
    robot = SimRobot(load_world(world_file), sonar_count=8, seed=robot_seed)
    return RobotServer(robot, ServerConfig(**config))  # type: ignore[arg-type]
