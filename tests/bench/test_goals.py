"""Which goals a run misses, as `bench` lists them and as `--plots failures` chooses plots."""

from __future__ import annotations

from typing import Any

from pioneer_bridge.bench.report import shortfalls

MET: dict[str, Any] = {
    "completed": True, "contacts": 0, "encountered": 2, "avoided": 2, "avoidance_rate": 1.0,
    "rms_mm": 12.0, "rejoin_mm": 900.0, "min_clearance_mm": 104.0,
}


def test_a_run_that_meets_every_goal_has_no_shortfall() -> None:
    assert shortfalls(MET) == {}
    # Nothing to measure is no shortfall: no obstacle near the path, no free stretch.
    assert shortfalls({**MET, "min_clearance_mm": None, "rms_mm": None,
                       "avoidance_rate": None, "rejoin_mm": None}) == {}


def test_each_goal_is_named_with_its_figure() -> None:
    assert shortfalls({**MET, "min_clearance_mm": 83.1}) == {"clearance": "clearance 83 mm < 100"}
    assert shortfalls({**MET, "min_clearance_mm": 100.0}) == {}
    missed = shortfalls({**MET, "completed": False, "contacts": 1, "avoided": 1,
                         "avoidance_rate": 0.5, "rms_mm": 31.5, "rejoin_mm": 1813.0},
                        rejoined=True)
    assert missed == {"completion": "not completed", "contacts": "1 contact(s)",
                      "avoidance": "avoided 1/2", "RMS": "RMS 31.5 mm > 25",
                      "rejoin": "rejoin 1813 mm > 1500"}
    assert shortfalls(MET, rejoined=False) == {"rejoin": "never rejoined after an avoidance"}
