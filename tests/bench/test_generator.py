"""The random world generator: reproducible from the seed, parseable, passable."""

from __future__ import annotations

import numpy as np

from pioneer_bridge.bench.generator import (
    GeneratorParams,
    check_passable,
    generate_suite,
    generate_world,
    self_clearance_mm,
)
from pioneer_bridge.bench.metrics import ENCOUNTER_MM, shape_reference_distance_mm
from sim.geometry import Circle


def test_same_seed_same_worlds_and_independent_of_n() -> None:
    a = generate_suite(7, 5)
    b = generate_suite(7, 5)
    assert [w.text for w in a] == [w.text for w in b]
    # Scenario 3 does not depend on how many scenarios are drawn.
    assert generate_world(7, 3).text == a[3].text
    assert generate_suite(8, 1)[0].text != a[0].text


def test_worlds_parse_with_the_one_loader_and_are_passable() -> None:
    p = GeneratorParams()
    encountered = planned_count = 0
    for gen in generate_suite(3, 12):
        world = gen.world()
        assert world.path is not None
        pts = np.asarray(gen.points)
        unforeseen = world.unforeseen_obstacles()
        assert unforeseen, gen.name
        assert world.known_obstacles(), gen.name
        obstacles = [(o.shape, o.known) for o in world.obstacles]
        start = (world.robot.x_mm, world.robot.y_mm)
        assert check_passable(pts, obstacles, p.gap_mm, start) is None, gen.name
        assert self_clearance_mm(pts, 3 * p.self_clearance_mm) >= p.self_clearance_mm
        planned = "planned by" in gen.text
        planned_count += planned
        # Known obstacles: the planner's path passes them at its inflation (robot radius 250 mm
        # + 100 mm margin, less a grid cell); a smooth random path keeps well clear of them.
        least = 250.0 if planned else p.known_clearance_mm - 1.0
        for o in world.known_obstacles():
            assert shape_reference_distance_mm(o.shape, pts) >= least, gen.name
        encountered += sum(
            shape_reference_distance_mm(o.shape, pts) < ENCOUNTER_MM for o in unforeseen
        )
    assert encountered >= 12  # most unforeseen obstacles sit on the path
    assert 0 < planned_count < 12  # both kinds of reference are drawn


def test_passability_check_catches_a_narrow_gap() -> None:
    pts = np.column_stack((np.linspace(0, 10000, 51), np.zeros(51)))
    tight = [(Circle(5000.0, 300.0, 150.0), False), (Circle(5000.0, -600.0, 150.0), False)]
    assert check_passable(pts, tight, 1500.0, (0.0, 0.0)) is not None
    apart = [(Circle(3000.0, 0.0, 150.0), False), (Circle(7000.0, 0.0, 150.0), False)]
    assert check_passable(pts, apart, 1500.0, (0.0, 0.0)) is None
    near_start = [(Circle(800.0, 0.0, 150.0), False)]
    assert "start" in (check_passable(pts, near_start, 1500.0, (0.0, 0.0)) or "")
