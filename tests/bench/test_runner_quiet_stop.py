"""In-process, the stale-SIP stop goes out when the daemon's reader would send it: the moment
the last SIP is 300 ms old, not at the next 100 ms tick whose SIP was lost."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import pytest

from pioneer_bridge.bench.controllers import build_reference, make_navigator
from pioneer_bridge.bench.linkmodel import LinkModel
from pioneer_bridge.bench.runner import CYCLE_S, Episode, RunOptions, step_navigators
from pioneer_bridge.bench.suites import paper_worlds_dir
from sim.world import load_world


@dataclass(frozen=True)
class LoseFrom(LinkModel):
    """Every SIP from tick ``first`` on is lost; a fixed latency of ``latency_ms`` ms."""

    first: int = 30
    ticks: list[int] = field(default_factory=lambda: [0])  # SIPs offered so far

    def sip_lost(self, rng: np.random.Generator, frame_bytes: int) -> bool:
        self.ticks[0] += 1
        return self.ticks[0] > self.first


@pytest.mark.parametrize("latency_ms", [12.0, 47.0, 83.0])
def test_the_stale_sip_stop_comes_300_ms_after_the_last_sip(latency_ms: float) -> None:
    world = load_world(paper_worlds_dir() / "sine-obstacle.toml")
    reference = build_reference(world, "default")
    link = LoseFrom(latency_ms=(latency_ms,), sip_loss=0.5)
    episode = Episode(world, make_navigator("default", reference, world.robot.model), reference,
                      RunOptions(seed=1, keep_sips=True, link=link))
    sent: list[tuple[float, float]] = []
    set_vel = episode.robot.set_vel

    def spy(v_mm_s: float) -> None:
        sent.append((episode.robot.t_s, v_mm_s))
        set_vel(v_mm_s)

    episode.robot.set_vel = spy  # type: ignore[method-assign]
    for _ in range(link.first + 8):
        inp = episode.observe()
        nav = step_navigators([episode.navigator], [inp])[0] if inp is not None else None
        episode.decide(nav)
    last_sip_s = episode.sips[-1][1]
    assert last_sip_s == pytest.approx((link.first - 1) * CYCLE_S + latency_ms / 1000.0)
    moving = [t for t, v in sent if t < last_sip_s + 0.3 and v != 0.0]
    assert moving, "the robot was driving when the SIPs stopped"
    stops = [t for t, v in sent if t > last_sip_s and v == 0.0]
    # Applied on the emulator's 10 ms physics grid, at or just before the moment.
    assert stops and last_sip_s + 0.29 <= stops[0] <= last_sip_s + 0.3 + 1e-9
