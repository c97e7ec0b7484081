"""The safety envelope under the controllers: a sonar memory and a footprint-aware limiter.

Pure code (numpy, no I/O, no clock, no asyncio): times and poses are arguments. One `Envelope`
per run and robot; per cycle::

    env = Envelope(robot_params("p2de"), EnvelopeConfig())
    env.observe([(index, range_mm), ...], pose_at_firing, t_s)    # the SIP's new readings
    verdict = env.limit(v_mm_s, w_deg_s, pose=pose, v_meas_mm_s=v, w_meas_deg_s=w,
                        age_s=age, latency_s=latency)
    # send verdict.v_mm_s, verdict.w_deg_s; log verdict.kind, .reason, .clearance_mm,
    # .points and len(env.memory)

The rules (memory decay and clearing, the motion model, the limiter's choices) are in
docs/envelope.md and in the docstrings of `memory`, `sweep`, `freshness`, `limiter` and `backoff`.
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence

from pioneer_bridge.envelope.backoff import BackOff
from pioneer_bridge.envelope.body import Body, Pose, PoseLike
from pioneer_bridge.envelope.config import EnvelopeConfig, non_default, parse_envelope
from pioneer_bridge.envelope.freshness import FreeSpace, free_space, stopping_speed
from pioneer_bridge.envelope.knownmap import KnownMap
from pioneer_bridge.envelope.limiter import Verdict, VerdictKind, limit_command
from pioneer_bridge.envelope.memory import LatestReading, SonarMemory
from protocol import RobotParams
from sim.geometry import Shape

__all__ = [
    "BackOff",
    "Body",
    "Envelope",
    "EnvelopeConfig",
    "FreeSpace",
    "KnownMap",
    "LatestReading",
    "Pose",
    "PoseLike",
    "SonarMemory",
    "Verdict",
    "VerdictKind",
    "free_space",
    "limit_command",
    "non_default",
    "parse_envelope",
    "stopping_speed",
]


class Envelope:
    """One robot's memory and limiter, built from its model's parameters."""

    def __init__(self, params: RobotParams, config: EnvelopeConfig | None = None,
                 known_obstacles: Sequence[Shape] = ()) -> None:
        """``known_obstacles``: the world's known obstacles (world frame), the map whose
        echoes the memory places on their surface (`KnownMap`, ``known_echo_mm``)."""
        self.config = config if config is not None else EnvelopeConfig()
        self.body = Body.from_params(params)
        self.memory = SonarMemory(params.sonar_poses, self.config,
                                  max_range_mm=params.sonar_max_range_mm)
        self.set_known_obstacles(known_obstacles)
        self.backoff = BackOff(self.config)

    def set_known_obstacles(self, shapes: Sequence[Shape]) -> None:
        """The known map from now on (a new world: `ctl path`); empty: none."""
        self.memory.known = (KnownMap(shapes, self.config.known_echo_mm)
                             if shapes and self.config.known_echo_mm > 0.0 else None)

    def observe(self, readings: Iterable[tuple[int, float]], pose: PoseLike, t_s: float) -> None:
        """Record sonar readings (index, range mm) fired at ``pose`` (world) and time ``t_s``,
        and apply the memory's decay; call it every cycle, with no readings if there are none."""
        self.memory.observe(readings, pose, t_s)

    def limit(self, v_mm_s: float, w_deg_s: float, *, pose: PoseLike, v_meas_mm_s: float,
              w_meas_deg_s: float, age_s: float, latency_s: float,
              in_flight: tuple[float, float] | None = None,
              hold_s: float | None = None) -> Verdict:
        """The limited command for the robot at ``pose`` (world, ``age_s`` old), moving at the
        measured speeds, commands taking ``latency_s`` to reach it (`limit_command`), or a
        back-off when a forward command has been kept stopped (`BackOff`).

        ``in_flight`` is the (v mm/s, w deg/s) the robot may reach before the command acts: the
        measured speeds moved toward the last command sent, at the robot's accelerations, over
        the data's age and the latency. The sweep's first phase runs at it instead of the
        measured speeds, which lag behind a robot still speeding up into a turn (None: the
        measured speeds). The back-off still judges standing from the measured speed.

        ``hold_s``: how long the command stays in force (`limit_command`; None: one period)."""
        flight_v, flight_w = in_flight if in_flight is not None else (v_meas_mm_s, w_meas_deg_s)

        def limit(v: float, w: float) -> Verdict:
            return limit_command(v, w, pose=pose, v_meas_mm_s=flight_v,
                                 w_meas_deg_s=flight_w, points=self.memory.points,
                                 body=self.body, config=self.config, age_s=age_s,
                                 latency_s=latency_s, latest=self.memory.latest,
                                 hold_s=hold_s)

        verdict = limit(v_mm_s, w_deg_s)
        if not self.config.enabled:
            return verdict
        return self.backoff.step(v_mm_s, verdict, pose=pose, v_meas_mm_s=v_meas_mm_s,
                                 limit=limit)
