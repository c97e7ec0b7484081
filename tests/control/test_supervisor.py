"""Switching (eqs 13-15): threshold, hysteresis, dwell, reasons, counts."""

from __future__ import annotations

from pioneer_bridge.control.config import SupervisorConfig
from pioneer_bridge.control.supervisor import Supervisor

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
