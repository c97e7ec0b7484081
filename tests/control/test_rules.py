"""Each rule at its peak gives its consequent; the avoidance base is complete and has the intent."""

from __future__ import annotations

import numpy as np
import pytest

from pioneer_bridge.control.config import load_controller_config
from pioneer_bridge.control.fuzzy import (
    CompiledFuzzy,
    FuzzySystem,
    Term,
    Variable,
    trapezoid_membership,
)
from pioneer_bridge.control.rules import (
    RANGE_LABELS,
    TABLE_V_ROT,
    TABLE_V_TS,
    avoidance_consequent,
    avoidance_rules,
    avoidance_system,
    tracking_rules,
    tracking_system,
)


def _peak_input(system: FuzzySystem, rule_index: int) -> list[float]:
    rule = system.rules[rule_index]
    given = dict(rule.when)
    # a don't-care input takes the peak of its first label (any value would do)
    return [v.term(given.get(v.name, v.terms[0].label)).peak() for v in system.inputs]


def _label_at(var_terms: tuple[Term, ...], value: float) -> str:
    degrees = {
        t.label: float(trapezoid_membership(np.asarray([value]), *t.trapezoid())[0])
        for t in var_terms
    }
    best: str = max(degrees, key=lambda k: degrees[k])
    return best


def _centroid_of(var: Variable, label: str, n: int) -> float:
    grid = np.linspace(var.lo, var.hi, n)
    mu = trapezoid_membership(grid, *var.term(label).trapezoid())
    return float((grid * mu).sum() / mu.sum())


@pytest.mark.parametrize("config", ["paper", "default"])
@pytest.mark.parametrize("which", ["tracking", "avoidance"])
def test_each_rule_at_its_peak_gives_its_consequent(config: str, which: str) -> None:
    cfg = load_controller_config(config)
    system = (
        tracking_system(cfg.tracking) if which == "tracking" else avoidance_system(cfg.avoidance)
    )
    comp = CompiledFuzzy(system)
    for r, rule in enumerate(system.rules):
        x = np.asarray([_peak_input(system, r)])
        w = comp.firing(x)[0, :-1]
        assert w[r] == pytest.approx(1.0)
        # at a peak no other rule with a different consequent fires as strongly
        out, _ = comp.evaluate(x)
        for o, var in enumerate(system.outputs):
            label = dict(rule.then)[var.name]
            others = [
                k for k in range(len(system.rules)) if dict(system.rules[k].then)[var.name] != label
            ]
            assert all(w[k] < 1e-9 for k in others), (r, rule, var.name)
            assert out[0, o] == pytest.approx(_centroid_of(var, label, system.n_samples))
            assert _label_at(var.terms, out[0, o]) == label


def test_tracking_far_rules_are_the_tables_and_near_rules_align() -> None:
    rules = tracking_rules()
    assert len(rules) == 12
    for rule in rules:
        when, then = dict(rule.when), dict(rule.then)
        if when["eta_mm"] == "far":
            phi, th = when["phi_min_deg"], when["theta_a_deg"]
            assert then == {"v_mm_s": TABLE_V_TS[phi][th], "w_deg_s": TABLE_V_ROT[phi][th]}
        else:
            assert "phi_min_deg" not in when  # phi is meaningless on the path
            assert then["w_deg_s"] == {"N": "TR", "Z": "ZE", "P": "TL"}[when["theta_a_deg"]]


def test_table_signs_follow_aria_ccw_positive() -> None:
    # target to the right (phi N) with no misalignment: turn right (negative RVEL)
    assert TABLE_V_ROT["N"]["Z"] == "TR" and TABLE_V_ROT["P"]["Z"] == "TL"
    assert TABLE_V_TS["Z"]["Z"] == "Max"


def test_avoidance_base_is_complete_27_rules() -> None:
    combos = {tuple(label for _, label in r.when) for r in avoidance_rules()}
    assert len(combos) == 27 == len(avoidance_rules())


@pytest.mark.parametrize("right", RANGE_LABELS)
@pytest.mark.parametrize("left", RANGE_LABELS)
def test_avoidance_intent(right: str, left: str) -> None:
    rank = RANGE_LABELS.index
    for front in RANGE_LABELS:
        vts, rot = avoidance_consequent(right, front, left)
        if front == "near":
            assert vts == "Z"  # never forward into a near front
            assert rot != "ZE"  # turn toward the more open side
        if rank(right) < rank(left):
            assert rot == "TL"  # away from the nearer (right) side
        if rank(left) < rank(right):
            assert rot == "TR"
    # slowing as the front closes
    order = ["Z", "Mm", "Max"]
    speeds = [order.index(avoidance_consequent(right, f, left)[0]) for f in RANGE_LABELS]
    assert speeds == sorted(speeds)
