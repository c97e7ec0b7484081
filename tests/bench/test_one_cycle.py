"""The benchmark measures the daemon's cycle: one SIP sequence, one set of commands and records.

An in-process run keeps the SIPs its cycle saw. Replayed, as framed bytes through the protocol
decoder, into the control loop the daemon builds for the same world (`RunPlan.make_loop` with
the daemon's default configuration), they give the same commands and the same cycle records,
cycle by cycle. And the batched lockstep (many robots sharing one fuzzy evaluation) gives the
same records as each robot stepped alone.
"""

from __future__ import annotations

from pathlib import Path

import pytest

from pioneer_bridge.bench.controllers import build_reference, make_navigator
from pioneer_bridge.bench.linkmodel import LinkModel
from pioneer_bridge.bench.runner import Episode, RunOptions, run_batch
from pioneer_bridge.bench.suites import paper_worlds_dir
from pioneer_bridge.config import DaemonConfig, PathSource
from pioneer_bridge.plan import build_plan
from protocol import Sip, StreamDecoder, decode_packet, encode_packet
from sim.world import load_world

WORLD = paper_worlds_dir() / "sine-obstacle.toml"


def _episode(controller: str, world_path: Path, seed: int, **opts: object) -> Episode:
    world = load_world(world_path)
    reference = build_reference(world, "paper" if controller == "paper" else "default")
    options = RunOptions(seed=seed, **opts)  # type: ignore[arg-type]
    return Episode(world, make_navigator(controller, reference, world.robot.model), reference,
                   options)


@pytest.mark.parametrize("controller", ["default", "paper"])
def test_the_daemons_loop_replays_the_benchmarks_sips_to_the_same_commands_and_records(
        controller: str) -> None:
    episode = _episode(controller, WORLD, seed=5, keep_sips=True,
                       link=LinkModel(sip_loss=0.05, sonar_loss=0.05))
    episode_commands: list[bytes] = []
    decide = episode.loop.decide

    def spy(sip: Sip, now_s: float, nav: object) -> object:
        out = decide(sip, now_s, nav)  # type: ignore[arg-type]
        episode_commands.append(out.commands)
        return out

    episode.loop.decide = spy  # type: ignore[method-assign]
    outcome = run_batch([episode])[0]
    assert len(episode.sips) > 300 and len(episode.sips) < outcome.trace.t_s.size  # some lost

    cfg = DaemonConfig(controller=controller, path=PathSource(world=WORLD))
    plan = build_plan(cfg)
    daemon_loop = plan.make_loop("p2de", cfg)
    daemon_loop.session_started(0.0)
    decoder = StreamDecoder()
    records, commands = [], []
    quiet_stops = 0
    for sip, now_s, latency_s in episode.sips:
        (body,) = decoder.feed(encode_packet(sip))
        wire_sip = decode_packet(body)
        assert wire_sip == sip
        # The reader's timeout: the stale-SIP stop when the last SIP got too old before this one.
        if daemon_loop.quiet_deadline_s < now_s:
            quiet_stops += daemon_loop.on_quiet(daemon_loop.quiet_deadline_s + 1e-9) is not None
        out = daemon_loop.on_sip(wire_sip, now_s)
        daemon_loop.note_latency(latency_s)  # as the daemon's reader does after the write
        commands.append(out.commands)
        records.append(daemon_loop.record(out))
    assert commands == episode_commands
    assert records == outcome.records
    assert quiet_stops > 0  # the replay went through stale-SIP stops too


def test_batched_lockstep_equals_each_robot_alone() -> None:
    worlds = sorted(paper_worlds_dir().glob("*.toml"))[:4]
    alone = [run_batch([_episode("default", w, seed=2)], batched=False)[0] for w in worlds]
    together = run_batch([_episode("default", w, seed=2) for w in worlds], batched=True)
    for a, b in zip(alone, together, strict=True):
        assert a.end_reason == b.end_reason
        assert len(a.records) == len(b.records) > 100
        for ra, rb in zip(a.records, b.records, strict=True):
            assert ra == rb
