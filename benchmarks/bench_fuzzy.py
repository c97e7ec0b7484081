"""Both fuzzy controllers per cycle: the compiled evaluator against scikit-fuzzy's reference.

Prints, in one run: the time of one cycle (tracking + avoidance, one robot) with
`skfuzzy.control.ControlSystemSimulation` and with the compiled numpy evaluator, their ratio
(goal: >= 500x), the largest disagreement on the inputs used, the time of a whole
`Navigator.step`, and the batch throughput for many robots at once.

    .venv/bin/python benchmarks/bench_fuzzy.py [--config default] [--cycles 200]
"""

from __future__ import annotations

import argparse
import time
import warnings

import numpy as np
from skfuzzy import control as ctrl

from pioneer_bridge.control import (
    Navigator,
    NavInput,
    dual_evaluator,
    line_trajectory,
    load_controller_config,
)
from pioneer_bridge.control.fuzzy import FuzzySystem, skfuzzy_reference


def _inputs(system: FuzzySystem, n: int, rng: np.random.Generator) -> np.ndarray:
    return np.column_stack([rng.uniform(v.lo, v.hi, n) for v in system.inputs])


def main() -> int:
    """Run the benchmark and print the figures."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--config", default="default", help="paper, default or a TOML file")
    parser.add_argument("--cycles", type=int, default=200, help="reference cycles to time")
    parser.add_argument("--seed", type=int, default=1)
    args = parser.parse_args()
    warnings.simplefilter("ignore", DeprecationWarning)  # skfuzzy's own np.maximum call

    config = load_controller_config(args.config)
    evaluator = dual_evaluator(config)
    systems = (evaluator.tracking, evaluator.avoidance)
    rng = np.random.default_rng(args.seed)
    n = args.cycles
    xt, xa = _inputs(systems[0], n, rng), _inputs(systems[1], n, rng)

    def reference(cache: bool) -> tuple[float, np.ndarray]:
        sims = [ctrl.ControlSystemSimulation(skfuzzy_reference(s), cache=cache) for s in systems]
        out = np.zeros((n, 4))
        t0 = time.perf_counter()
        for k in range(n):
            for s, sim, x, col in ((systems[0], sims[0], xt, 0), (systems[1], sims[1], xa, 2)):
                for i, var in enumerate(s.inputs):
                    sim.input[var.name] = float(x[k, i])
                sim.compute()
                out[k, col] = sim.output["v_mm_s"]
                out[k, col + 1] = sim.output["w_deg_s"]
        return (time.perf_counter() - t0) / n, out

    # the default simulation (cache on: no hits on fresh inputs) and one with the cache off
    t_ref, ref = reference(cache=True)
    t_ref_nocache, _ = reference(cache=False)

    reps = max(20, 20_000 // n)
    got = np.zeros((n, 4))
    t0 = time.perf_counter()
    for _ in range(reps):
        for k in range(n):
            to, ao, _ = evaluator.evaluate(xt[k : k + 1], xa[k : k + 1])
    t_comp = (time.perf_counter() - t0) / (reps * n)
    for k in range(n):
        to, ao, _ = evaluator.evaluate(xt[k : k + 1], xa[k : k + 1])
        got[k] = [to[0, 0], to[0, 1], ao[0, 0], ao[0, 1]]
    spans = [v.hi - v.lo for s in systems for v in s.outputs]
    worst = float((np.abs(got - ref) / spans).max())

    print(f"config: {config.name}  (Mamdani min/max/centroid, {systems[0].n_samples} samples)")
    print(f"scikit-fuzzy ControlSystemSimulation, both controllers: {t_ref * 1e3:9.3f} ms/cycle")
    print(f"  (the same, cache=False:                             {t_ref_nocache * 1e3:9.3f} ms)")
    print(f"compiled numpy evaluator,             both controllers: {t_comp * 1e6:9.1f} us/cycle")
    print(f"ratio: {t_ref / t_comp:.0f}x faster than the default simulation (goal >= 500x)")
    print(f"largest disagreement over {n} cycles: {worst * 100:.3f} % of the output range")

    traj = line_trajectory((0.0, 0.0), (100_000.0, 0.0), 20.0)
    nav = Navigator(config, traj)
    sonar = [900.0, None, 1200.0, 2000.0, 2500.0, 800.0, None, 3000.0]
    steps = 5000
    t0 = time.perf_counter()
    for k in range(steps):
        nav.step(NavInput(k * 20.0, 30.0, 0.05, sonar))
    t_nav = (time.perf_counter() - t0) / steps
    print(f"Navigator.step (search + supervisor + both controllers): {t_nav * 1e6:.1f} us/cycle")

    print("batch (both controllers for B robots in one call):")
    for b in (1, 10, 100, 1000, 10000):
        bt, ba = _inputs(systems[0], b, rng), _inputs(systems[1], b, rng)
        reps = max(3, 20_000 // b)
        t0 = time.perf_counter()
        for _ in range(reps):
            evaluator.evaluate(bt, ba)
        per_call = (time.perf_counter() - t0) / reps
        print(
            f"  B={b:6d}: {per_call * 1e3:9.3f} ms/call, {per_call / b * 1e6:8.2f} us/robot, "
            f"{b / per_call:12.0f} robot-cycles/s"
        )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
