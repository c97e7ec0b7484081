"""Switching (eqs 13-15): threshold, hysteresis, dwell, reasons, counts."""

from __future__ import annotations

import copy
import tomllib

import pytest

from pioneer_bridge.control.config import (
    SupervisorConfig,
    _builtin_text,
    config_from_dict,
    load_controller_config,
)
from pioneer_bridge.control.supervisor import Supervisor
from pioneer_bridge.errors import ConfigError

FAR = 5000.0


def _run(sup: Supervisor, fronts: list[float]) -> list[str]:
    return [sup.step((FAR, f, FAR)).mode for f in fronts]


def test_paper_switch_is_one_threshold_at_350() -> None:
    sup = Supervisor(SupervisorConfig(350.0, 350.0, 0, FAR))
    assert _run(sup, [400.0, 350.0, 351.0, 349.0, 351.0]) == [
        "track",
        "avoid",
        "track",
        "avoid",
        "track",
    ]
    assert sup.switches == 4  # chatter at the threshold: the reason for hysteresis


def test_hysteresis_enter_350_leave_450() -> None:
    sup = Supervisor(SupervisorConfig(350.0, 450.0, 0, FAR))
    modes = _run(sup, [400.0, 340.0, 360.0, 420.0, 449.0, 450.0, 451.0, 400.0, 351.0, 350.0])
    assert modes == [
        "track",
        "avoid",
        "avoid",
        "avoid",
        "avoid",
        "avoid",
        "track",
        "track",
        "track",
        "avoid",
    ]
    assert sup.switches == 3


def test_minimum_dwell_delays_leaving_but_never_entering() -> None:
    sup = Supervisor(SupervisorConfig(350.0, 450.0, 3, FAR))
    modes = _run(sup, [300.0, 500.0, 500.0, 500.0, 300.0])
    assert modes == ["avoid", "avoid", "avoid", "track", "avoid"]  # entered at once after leaving


def test_switch_reasons_name_the_group_and_the_threshold() -> None:
    sup = Supervisor(SupervisorConfig(350.0, 450.0, 2, FAR))
    s = sup.step((320.0, FAR, FAR))
    assert s.mode == "avoid" and s.switch_reason == "right 320 mm <= 350 mm" and s.switches == 1
    assert sup.step((FAR, FAR, 400.0)).switch_reason is None
    s = sup.step((FAR, FAR, FAR))
    assert s.mode == "track" and s.switch_reason == "all groups > 450 mm after 2 cycles"
    assert s.switches == 2 and s.cycles_in_mode == 1


def test_time_to_collision_enters_before_the_distance_at_speed() -> None:
    sup = Supervisor(SupervisorConfig(350.0, 450.0, 0, FAR, ttc_s=1.5))
    assert sup.step((FAR, 560.0, FAR), 350.0).mode == "track"      # 1.6 s away
    s = sup.step((FAR, 520.0, FAR), 350.0)                           # 1.49 s away
    assert s.mode == "avoid" and s.switch_reason == "front 520 mm: 1.49 s at 350 mm/s <= 1.5 s"


def test_time_to_collision_is_off_when_standing_unknown_or_zero() -> None:
    for ttc, v in ((1.5, 0.0), (1.5, None), (1.5, -200.0), (0.0, 350.0)):
        sup = Supervisor(SupervisorConfig(350.0, 450.0, 0, FAR, ttc_s=ttc))
        assert sup.step((FAR, 400.0, FAR), v).mode == "track"
        assert sup.step((FAR, 350.0, FAR), v).mode == "avoid"        # the distance still counts


def test_only_the_front_group_counts_for_the_time() -> None:
    sup = Supervisor(SupervisorConfig(350.0, 450.0, 0, FAR, ttc_s=1.5))
    assert sup.step((400.0, FAR, 400.0), 350.0).mode == "track"


def test_leaving_needs_the_front_past_the_time_threshold_by_the_hysteresis_band() -> None:
    sup = Supervisor(SupervisorConfig(350.0, 450.0, 0, FAR, ttc_s=1.5))
    assert sup.step((FAR, 500.0, FAR), 350.0).mode == "avoid"
    # 1.5 s x 300 mm/s + (450 - 350) = 550 mm: the front must be past that to leave at 300 mm/s
    assert sup.step((FAR, 550.0, FAR), 300.0).mode == "avoid"
    s = sup.step((FAR, 551.0, FAR), 300.0)
    assert s.mode == "track"
    assert s.switch_reason == "all groups > 450 mm after 2 cycles, front > 550 mm"
    # slow (as in avoidance), the distances alone decide
    sup.step((FAR, 300.0, FAR), 100.0)
    assert sup.step((FAR, 451.0, FAR), 100.0).mode == "track"


def test_ttc_is_off_in_paper_on_in_default_and_checked() -> None:
    assert load_controller_config("paper").supervisor.ttc_s == 0.0
    assert load_controller_config("default").supervisor.ttc_s > 0.0
    data = copy.deepcopy(tomllib.loads(_builtin_text("default")))
    for value, problem in ((-1.0, "must be >= 0.0, got -1.0"),
                           ("soon", "expected a number, got 'soon'")):
        data["supervisor"]["ttc_s"] = value
        with pytest.raises(ConfigError, match=rf"^t.toml: supervisor.ttc_s: {problem}$"):
            config_from_dict(data, source="t.toml")
    del data["supervisor"]["ttc_s"]                     # absent: off, as files written before it
    assert config_from_dict(data).supervisor.ttc_s == 0.0


def _passage_supervisor(**kw: float) -> Supervisor:
    settings = {"passage_ahead_mm": 1000.0, "passage_side_mm": 450.0, **kw}
    return Supervisor(SupervisorConfig(350.0, 450.0, 5, FAR, ttc_s=1.8, **settings))


def test_a_passage_is_tracked_through_and_ends_avoidance_at_once() -> None:
    sup = _passage_supervisor()
    # Both sides near, nothing straight ahead for 3 m: no switch, at speed either.
    state = sup.step((300.0, 320.0, 310.0), 350.0, ahead_mm=3000.0)
    assert state.mode == "track" and state.in_passage
    assert sup.switches == 0
    # Avoiding an obstacle on the right, then walls on both sides and the way ahead open: the
    # robot tracks again at once, the dwell notwithstanding, with the reason.
    sup = _passage_supervisor()
    assert sup.step((300.0, FAR, FAR), 100.0, ahead_mm=FAR).mode == "avoid"
    state = sup.step((300.0, 340.0, 400.0), 100.0, ahead_mm=2000.0)
    assert state.mode == "track"
    assert state.switch_reason == "passage: right 300 mm, left 400 mm, ahead 2000 mm"


@pytest.mark.parametrize(("groups", "ahead"), [
    ((300.0, 320.0, 310.0), 900.0),     # something straight ahead within 1 m
    ((300.0, 320.0, 460.0), 3000.0),    # the left side is open: not a passage
    ((460.0, 320.0, 300.0), 3000.0),    # the right side is open
    ((300.0, 320.0, 310.0), None),      # the way ahead not known
])
def test_anything_else_near_both_sides_switches_as_before(
        groups: tuple[float, float, float], ahead: float | None) -> None:
    state = _passage_supervisor().step(groups, 100.0, ahead_mm=ahead)
    assert state.mode == "avoid" and not state.in_passage


def test_the_passage_rule_is_off_in_paper_and_when_zero() -> None:
    paper = load_controller_config("paper").supervisor
    assert paper.passage_ahead_mm == 0.0
    assert load_controller_config("default").supervisor.passage_ahead_mm > 0.0
    sup = _passage_supervisor(passage_ahead_mm=0.0)
    assert sup.step((300.0, 320.0, 310.0), 100.0, ahead_mm=FAR).mode == "avoid"
