"""The run plan: world file, CSV and shape paths, start pose, and errors naming file and key."""

from pathlib import Path

import pytest

from pioneer_bridge.config import DaemonConfig, PathSource, StartPose, load_config
from pioneer_bridge.errors import PlanError
from pioneer_bridge.plan import build_plan, load_path_file

WORLD = """
[robot]
model = "p2de"
start = [100.0, 200.0, 90.0]

[path]
kind = "line"
from = [100.0, 200.0]
to = [100.0, 1200.0]
"""


def test_world_file_gives_path_start_and_model(tmp_path: Path) -> None:
    world = tmp_path / "w.toml"
    world.write_text(WORLD)
    plan = build_plan(DaemonConfig(path=PathSource(world=world)))
    assert plan.start == StartPose(100.0, 200.0, 90.0)
    assert plan.model == "p2de"
    assert plan.world_file == world
    first, last = plan.trajectory.point(0), plan.trajectory.point(plan.trajectory.n)
    assert first[:2] == pytest.approx((100.0, 200.0))
    assert last[:2] == pytest.approx((100.0, 1200.0))


def test_configured_start_wins_over_the_world(tmp_path: Path) -> None:
    world = tmp_path / "w.toml"
    world.write_text(WORLD)
    plan = build_plan(DaemonConfig(path=PathSource(world=world), start=StartPose(1, 2, 3)))
    assert plan.start == StartPose(1, 2, 3)


def test_shape_path_from_the_configuration(tmp_path: Path) -> None:
    config = tmp_path / "config.toml"
    config.write_text('[path]\nkind = "circle"\ncenter = [0.0, 1000.0]\nradius = 1000.0\n')
    plan = build_plan(load_config(config, explicit=True))
    assert plan.trajectory.length_mm() == pytest.approx(2 * 3.14159 * 1000.0, rel=0.01)
    assert plan.model is None and plan.world is None


def test_bad_shape_names_the_configuration_and_key(tmp_path: Path) -> None:
    config = tmp_path / "config.toml"
    config.write_text('[path]\nkind = "circle"\ncenter = [0.0, 1000.0]\nradius = -5\n')
    with pytest.raises(PlanError, match=r"config\.toml: path\.radius"):
        build_plan(load_config(config, explicit=True))


def test_a_non_finite_shape_value_names_the_configuration_and_key(tmp_path: Path) -> None:
    config = tmp_path / "config.toml"
    config.write_text('[path]\nkind = "circle"\ncenter = [0.0, inf]\nradius = 1000.0\n')
    where = r"config\.toml: \[path\]: center: \[0\.0, inf\] is not finite"
    with pytest.raises(PlanError, match=where):
        build_plan(load_config(config, explicit=True))


def test_csv_path_and_its_errors(tmp_path: Path) -> None:
    csv = tmp_path / "p.csv"
    csv.write_text("x_mm,y_mm\n0,0\n1000,0\n2000,0\n")
    plan = build_plan(DaemonConfig(path=PathSource(csv=csv)))
    assert plan.trajectory.point(plan.trajectory.n)[0] == pytest.approx(2000.0)
    bad = tmp_path / "bad.csv"
    bad.write_text("0,0\n1000,zero\n")
    with pytest.raises(PlanError, match=r"bad\.csv:2"):
        build_plan(DaemonConfig(path=PathSource(csv=bad)))
    with pytest.raises(PlanError, match="no such file"):
        build_plan(DaemonConfig(path=PathSource(csv=tmp_path / "none.csv")))


def test_no_path_and_unknown_controller(tmp_path: Path) -> None:
    assert build_plan(DaemonConfig()).trajectory is None
    with pytest.raises(PlanError, match="controller"):
        build_plan(DaemonConfig(controller=str(tmp_path / "nope.toml")))


def test_new_path_file_keeps_the_controller(tmp_path: Path) -> None:
    current = build_plan(DaemonConfig())
    csv = tmp_path / "next.csv"
    csv.write_text("0,0\n0,1500\n")
    plan = load_path_file(csv, current, "p2de")
    assert plan.trajectory is not None and plan.controller is current.controller
    world = tmp_path / "nopath.toml"
    world.write_text('[robot]\nmodel = "p2de"\n')
    with pytest.raises(PlanError, match=r"nopath\.toml: path"):
        load_path_file(world, current, "p2de")


def test_absurdly_fine_spacing_is_refused(tmp_path: Path) -> None:
    world = tmp_path / "fine.toml"
    world.write_text('[path]\nkind = "circle"\ncenter = [0.0, 500.0]\nradius = 500.0\n'
                     "spacing_mm = 1e-9\n")
    with pytest.raises(PlanError, match=r"fine\.toml: path\.spacing_mm"):
        build_plan(DaemonConfig(path=PathSource(world=world)))


def test_the_loop_gets_the_worlds_known_obstacles_as_the_envelopes_map(tmp_path: Path) -> None:
    world = tmp_path / "w.toml"
    world.write_text(WORLD + """
[[obstacles]]
kind = "box"
min = [500.0, 600.0]
max = [700.0, 800.0]

[[obstacles]]
kind = "circle"
center = [-500.0, 600.0]
radius = 100.0
known = false
""")
    plan = build_plan(DaemonConfig(path=PathSource(world=world)))
    assert len(plan.known_shapes()) == 1  # the unforeseen circle is not on the map
    loop = plan.make_loop("p2de", DaemonConfig())
    assert loop.envelope is not None and loop.envelope.memory.known is not None
    assert len(loop.envelope.memory.known) == 1
    # No world (a CSV path, a shape, no path) gives no map.
    bare = build_plan(DaemonConfig()).make_loop("p2de", DaemonConfig())
    assert bare.envelope is not None and bare.envelope.memory.known is None
