"""The compiled evaluator against scikit-fuzzy (Mamdani) and a plain loop (Sugeno)."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from skfuzzy import control as ctrl

from pioneer_bridge.control.config import load_controller_config
from pioneer_bridge.control.fuzzy import (
    CompiledFuzzy,
    FuzzySystem,
    Rule,
    Term,
    Variable,
    plain_sugeno,
    skfuzzy_reference,
)
from pioneer_bridge.control.rules import avoidance_system, tracking_system

CFG = load_controller_config("default")
SYSTEMS = {"tracking": tracking_system(CFG.tracking), "avoidance": avoidance_system(CFG.avoidance)}


def _random_inputs(system: FuzzySystem, n: int, seed: int) -> np.ndarray:
    rng = np.random.default_rng(seed)
    return np.column_stack([rng.uniform(v.lo, v.hi, n) for v in system.inputs])


@pytest.mark.filterwarnings("ignore::DeprecationWarning")  # skfuzzy's own np.maximum call
@pytest.mark.parametrize("name", ["tracking", "avoidance"])
def test_compiled_mamdani_agrees_with_skfuzzy_on_10000_inputs(name: str) -> None:
    system = SYSTEMS[name]
    x = _random_inputs(system, 10_000, seed=7)
    sim = ctrl.ControlSystemSimulation(skfuzzy_reference(system))
    for i, var in enumerate(system.inputs):
        sim.input[var.name] = x[:, i]
    sim.compute()
    out, fired = CompiledFuzzy(system).evaluate(x)
    assert fired.all()
    for o, var in enumerate(system.outputs):
        err = np.abs(out[:, o] - np.asarray(sim.output[var.name])) / (var.hi - var.lo)
        assert err.max() <= 0.005, (name, var.name, float(err.max()))


@pytest.mark.parametrize("name", ["tracking", "avoidance"])
def test_compiled_sugeno_equals_a_plain_evaluation(name: str) -> None:
    system = dataclasses.replace(SYSTEMS[name], inference="sugeno")
    x = _random_inputs(system, 300, seed=3)
    out, _ = CompiledFuzzy(system).evaluate(x)
    for k in range(len(x)):
        ref = plain_sugeno(system, {v.name: x[k, i] for i, v in enumerate(system.inputs)})
        for o, var in enumerate(system.outputs):
            assert out[k, o] == pytest.approx(ref[var.name], abs=1e-9)


def test_a_joint_evaluator_equals_the_two_single_ones() -> None:
    t, a = SYSTEMS["tracking"], SYSTEMS["avoidance"]
    xt, xa = _random_inputs(t, 500, 1), _random_inputs(a, 500, 2)
    joint, fired = CompiledFuzzy([t, a]).evaluate(np.concatenate([xt, xa], axis=1))
    np.testing.assert_allclose(joint[:, :2], CompiledFuzzy(t).evaluate(xt)[0])
    np.testing.assert_allclose(joint[:, 2:], CompiledFuzzy(a).evaluate(xa)[0])
    assert fired.shape == (500, 2) and fired.all()


def test_batch_rows_equal_single_evaluations() -> None:
    t = SYSTEMS["tracking"]
    x = _random_inputs(t, 50, 9)
    comp = CompiledFuzzy(t)
    batch, _ = comp.evaluate(x)
    for k in range(50):
        one, fired = comp.evaluate_one(x[k])
        assert one == pytest.approx(tuple(batch[k]))
        assert fired == (True,)


def _gap_system() -> FuzzySystem:
    x = Variable("x", 0.0, 10.0, (Term("low", "trimf", (0.0, 0.0, 2.0)),))
    y = Variable("y", 0.0, 1.0, (Term("a", "trimf", (0.0, 0.5, 1.0)),))
    return FuzzySystem("gap", (x,), (y,), (Rule((("x", "low"),), (("y", "a"),)),))


def test_no_rule_fired_gives_nan_and_a_false_flag_not_the_midpoint() -> None:
    comp = CompiledFuzzy(_gap_system())
    out, fired = comp.evaluate([[5.0], [1.0]])
    assert np.isnan(out[0, 0]) and not fired[0, 0]
    assert out[1, 0] == pytest.approx(0.5) and fired[1, 0]


def test_inputs_outside_the_universe_are_clipped_like_skfuzzy() -> None:
    comp = CompiledFuzzy(SYSTEMS["avoidance"])
    inside, _ = comp.evaluate([[5000.0, 5000.0, 5000.0]])
    outside, _ = comp.evaluate([[9000.0, 1e6, 5001.0]])
    np.testing.assert_allclose(inside, outside)


@pytest.mark.filterwarnings("ignore::DeprecationWarning")
def test_labels_whose_ramps_cross_the_universe_edges_agree_with_skfuzzy() -> None:
    x = Variable(
        "x",
        0.0,
        10.0,
        (Term("lo", "trimf", (-10.0, 2.0, 6.0)), Term("hi", "trapmf", (4.0, 8.0, 9.0, 15.0))),
    )
    y = Variable(
        "y", 0.0, 1.0, (Term("a", "trimf", (0.0, 0.2, 0.6)), Term("b", "trimf", (0.4, 0.8, 1.0)))
    )
    system = FuzzySystem(
        "edges",
        (x,),
        (y,),
        (Rule((("x", "lo"),), (("y", "a"),)), Rule((("x", "hi"),), (("y", "b"),))),
    )
    xs = np.linspace(-5.0, 15.0, 81)
    sim = ctrl.ControlSystemSimulation(skfuzzy_reference(system))
    sim.input["x"] = xs
    sim.compute()
    out, _ = CompiledFuzzy(system).evaluate(xs[:, None])
    assert np.abs(out[:, 0] - np.asarray(sim.output["y"])).max() <= 0.005


@pytest.mark.parametrize("inference", ["mamdani", "sugeno"])
def test_outputs_stay_within_their_ranges_for_any_input(inference: str) -> None:
    rng = np.random.default_rng(11)
    for system in SYSTEMS.values():
        sys_ = dataclasses.replace(system, inference=inference)
        x = np.column_stack(
            [rng.uniform(v.lo - 2 * (v.hi - v.lo), v.hi * 3, 2000) for v in sys_.inputs]
        )
        out, fired = CompiledFuzzy(sys_).evaluate(x)
        assert fired.all()
        for o, var in enumerate(sys_.outputs):
            assert (out[:, o] >= var.lo - 1e-9).all() and (out[:, o] <= var.hi + 1e-9).all()
