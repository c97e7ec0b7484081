"""Sonar: ranges against known geometry, firing schedule, specular loss, limits, determinism."""

import math
from pathlib import Path

import numpy as np
import pytest

from protocol.robots import robot_params
from sim.geometry import Circle, Polygon, Shape, ShapeSet, body_corners, wall_polygon
from sim.robot import SimRobot
from sim.sonar import SonarConfig, SonarModel, SonarSchedule
from sim.world import load_world, parse_world

WORLDS = Path(__file__).resolve().parents[2] / "sim" / "worlds"
NOISELESS = SonarConfig(noise_mm=0.0)


def _model(shapes: list[Shape], config: SonarConfig = NOISELESS, seed: int = 0) -> SonarModel:
    return SonarModel(ShapeSet(shapes), config, np.random.default_rng(seed))


def _ring(robot: SimRobot, seconds: float = 0.32) -> dict[int, float]:
    robot.step(seconds)
    return {r.index: r.range_mm for r in robot.readings()}


def test_front_ring_against_a_wall_at_known_distance() -> None:
    robot = SimRobot(load_world(WORLDS / "sonar_wall.toml"), sonar=NOISELESS, sonar_count=8)
    ranges = _ring(robot)
    assert sorted(ranges) == list(range(8))
    poses = robot_params("p2de").sonar_poses
    # Sonars 3 and 4 (±10°) have the wall normal inside their 30° cone: perpendicular range.
    assert ranges[3] == pytest.approx(2000.0 - poses[3].x_mm)
    assert ranges[4] == pytest.approx(2000.0 - poses[4].x_mm)
    # Sonars 2 and 5 (±30°): nearest echo along the cone edge at 15°.
    assert ranges[2] == pytest.approx((2000.0 - poses[2].x_mm) / math.cos(math.radians(15.0)))
    # Sonars 0 and 7 look sideways: the wall is beyond 5000 mm inside their cones.
    assert ranges[0] == ranges[7] == 5000.0


def test_noise_is_gaussian_around_the_true_range() -> None:
    config = SonarConfig(noise_mm=10.0)
    model = _model([wall_polygon((1500.0, -2000.0), (1500.0, 2000.0), 20.0)], config, seed=7)
    ranges = model.measure([0.0] * 2000, [0.0] * 2000, [0.0] * 2000)
    assert float(np.mean(ranges)) == pytest.approx(1490.0, abs=1.0)
    assert float(np.std(ranges)) == pytest.approx(10.0, rel=0.1)


def test_blind_zone_and_maximum_range() -> None:
    model = _model([Circle(150.0, 0.0, 100.0), Circle(0.0, 7000.0, 100.0)])
    near, far, nothing = model.measure(
        [0.0, 0.0, 0.0], [0.0, 0.0, 0.0], [0.0, math.pi / 2, math.pi]
    )
    assert near == 100.0  # 50 mm away, inside the 100 mm blind zone
    assert far == 5000.0  # 6900 mm away: beyond the maximum
    assert nothing == 5000.0


def test_specular_loss_beyond_the_incidence_angle() -> None:
    # A wall through (1000, 0) whose normal is 70° from the sonar axis: every ray of a 30° cone
    # meets it at 55°..85° incidence.
    tilt = math.radians(70.0)
    d = (math.cos(tilt + math.pi / 2), math.sin(tilt + math.pi / 2))
    wall = wall_polygon(
        (1000.0 - 3000.0 * d[0], -3000.0 * d[1]), (1000.0 + 3000.0 * d[0], 3000.0 * d[1]), 2.0
    )
    lost = _model([wall], SonarConfig(noise_mm=0.0, max_incidence_deg=50.0))
    assert lost.measure([0.0], [0.0], [0.0])[0] == 5000.0
    heard = _model([wall], SonarConfig(noise_mm=0.0, max_incidence_deg=89.0))
    assert heard.measure([0.0], [0.0], [0.0])[0] < 1000.0
    # Head-on (along the wall's normal), the same wall echoes at its perpendicular distance.
    assert lost.measure([0.0], [0.0], [tilt])[0] == pytest.approx(1000.0 * math.cos(tilt) - 1.0)


def test_a_nearer_glancing_surface_hides_what_is_behind_it() -> None:
    # The glancing wall reflects the sound away; the pillar behind it is not heard through it.
    glancing = wall_polygon((500.0, -1000.0), (700.0, 1000.0), 2.0)
    config = SonarConfig(noise_mm=0.0, max_incidence_deg=30.0, cone_deg=0.0, rays=1)
    model = _model([glancing, Circle(2000.0, 0.0, 200.0)], config)
    assert model.measure([0.0], [0.0], [math.radians(60.0)])[0] == 5000.0
    open_model = _model([Circle(2000.0, 0.0, 200.0)], config)
    assert open_model.measure([0.0], [0.0], [0.0])[0] == pytest.approx(1800.0)


def test_firing_schedule_two_or_three_readings_per_100_ms() -> None:
    robot = SimRobot(load_world(WORLDS / "sonar_wall.toml"), sonar_count=8)
    counts, order, times = [], [], []
    for _ in range(40):
        robot.step(0.1)
        got = robot.readings()
        counts.append(len(got))
        order += [r.index for r in got]
        times += [r.t_s for r in got]
    assert set(counts) == {2, 3}
    assert sum(counts) == 100  # one reading every 40 ms for 4 s
    assert order[:10] == [0, 1, 2, 3, 4, 5, 6, 7, 0, 1]
    assert times[:3] == pytest.approx([0.04, 0.08, 0.12])


def test_two_arrays_fire_together_and_polling_reorders() -> None:
    robot = SimRobot(load_world(WORLDS / "sonar_wall.toml"))  # all 16 sonars, two arrays
    robot.step(0.08)
    assert [(r.index, r.t_s) for r in robot.readings()] == [
        (0, pytest.approx(0.04)),
        (8, pytest.approx(0.04)),
        (1, pytest.approx(0.08)),
        (9, pytest.approx(0.08)),
    ]
    robot.set_polling([4, 3, 3])
    robot.step(0.2)
    assert [r.index for r in robot.readings()] == [4, 3, 3, 4, 3]
    robot.set_polling([])
    robot.step(0.2)
    assert robot.readings() == []


def test_sonar_off_fires_nothing_and_polling_checks_indices() -> None:
    robot = SimRobot(load_world(WORLDS / "sonar_wall.toml"), sonar_count=8)
    robot.set_sonar_enabled(False)
    robot.step(1.0)
    assert robot.readings() == [] and not robot.sonar_enabled
    robot.set_sonar_enabled(True)
    robot.step(0.04)
    assert len(robot.readings()) == 1
    with pytest.raises(ValueError, match="out of range"):
        robot.set_polling([8])


def test_schedule_slots_are_exact_multiples_of_the_period() -> None:
    schedule = SonarSchedule(3, 0.05)
    fired = []
    for _ in range(5):
        fired.append((round(schedule.next_time_s, 9), schedule.fire()))
    assert fired == [(0.05, [0]), (0.1, [1]), (0.15, [2]), (0.2, [0]), (0.25, [1])]


def test_same_seed_same_readings_other_seed_differs() -> None:
    world = load_world(WORLDS / "circle_obstacles.toml")

    def run(seed: int) -> list[tuple[int, float]]:
        robot = SimRobot(world, seed=seed, sonar_count=8)
        robot.enable_motors(True)
        robot.set_vel(300.0)
        robot.set_rvel(8.0)
        out = []
        for _ in range(30):
            robot.step(0.1)
            out += [(r.index, r.range_mm) for r in robot.readings()]
        return out

    assert run(11) == run(11)
    assert run(11) != run(12)


def test_config_is_validated() -> None:
    with pytest.raises(ValueError, match="rays"):
        SonarConfig(rays=0)
    with pytest.raises(ValueError, match="min_range_mm"):
        SonarConfig(min_range_mm=6000.0)


def test_cone_width_matters() -> None:
    # A pillar 20° off the sonar axis: inside a 60° cone, outside a 30° one.
    world = parse_world(
        '[[obstacles]]\nkind = "circle"\ncenter = [1879.4, 684.0]\nradius = 50.0\n', Path("w.toml")
    )
    narrow = _model([world.obstacles[0].shape], SonarConfig(noise_mm=0.0, cone_deg=30.0))
    wide = _model([world.obstacles[0].shape], SonarConfig(noise_mm=0.0, cone_deg=60.0, rays=13))
    assert narrow.measure([0.0], [0.0], [0.0])[0] == 5000.0
    assert wide.measure([0.0], [0.0], [0.0])[0] == pytest.approx(1950.0, abs=5.0)


def _square_corner_first(range_mm: float, bearing_deg: float, side_mm: float = 200.0) -> Polygon:
    """A square whose corner points at the origin from ``range_mm`` away at ``bearing_deg``:
    both faces meet the line of sight at 45°, within the echo's incidence limit."""
    a = math.radians(bearing_deg)
    centre = range_mm + side_mm / math.sqrt(2.0)  # the corner, then half the diagonal beyond
    half = side_mm / 2.0
    return Polygon(body_corners(centre * math.cos(a), centre * math.sin(a), a + math.pi / 4.0,
                                half, half, side_mm))


def test_a_corner_between_two_rays_reads_near_its_range() -> None:
    # The corner 2.5° off the axis: halfway between two rays of a cone sampled every 5°, whose
    # rays beside it meet the faces behind it; the default 1° sampling reads within 3 mm.
    corner: list[Shape] = [_square_corner_first(300.0, 2.5)]
    assert _model(corner).measure([0.0], [0.0], [0.0])[0] == pytest.approx(300.0, abs=3.0)
    coarse = _model(corner, SonarConfig(noise_mm=0.0, rays=7)).measure([0.0], [0.0], [0.0])[0]
    assert coarse > 310.0


def test_wall_at_known_distance_within_the_default_noise() -> None:
    robot = SimRobot(load_world(WORLDS / "sonar_wall.toml"), seed=5, sonar_count=8)
    sigma = robot.sonar_config.noise_mm
    robot.step(32.0)  # 100 full rings
    front = [r.range_mm for r in robot.readings() if r.index in (3, 4)]
    assert len(front) == 200
    assert all(abs(r - 1834.0) < 5.0 * sigma for r in front)
    assert float(np.mean(front)) == pytest.approx(1834.0, abs=3.0 * sigma / math.sqrt(200))
    assert float(np.std(front)) == pytest.approx(sigma, rel=0.25)
