"""The world loader: every path and obstacle kind, and every refusal naming file/table/field."""

from pathlib import Path

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from sim.geometry import Box, Circle, Polygon, point_in_shape
from sim.world import (
    CirclePath,
    CsvPath,
    LinePath,
    PlanPath,
    PolylinePath,
    SinePath,
    WorldError,
    load_world,
    parse_world,
)

WORLDS = Path(__file__).resolve().parents[2] / "sim" / "worlds"

ROBOT = '[robot]\nmodel = "p2de"\nstart = [0.0, 0.0, 0.0]\n'


def _write(tmp_path: Path, text: str, name: str = "w.toml") -> Path:
    path = tmp_path / name
    path.write_text(text)
    return path


def _error(tmp_path: Path, text: str) -> str:
    path = _write(tmp_path, text)
    with pytest.raises(WorldError) as info:
        load_world(path)
    message = str(info.value)
    assert str(path) in message  # every error names the file
    return message


def test_issue_example_loads(tmp_path: Path) -> None:
    world = load_world(
        _write(
            tmp_path,
            ROBOT
            + '[path]\nkind = "circle"\ncenter = [0.0, 2000.0]\nradius = 2000.0\n'
            + "spacing_mm = 20.0\n"
            + '[[obstacles]]\nkind = "circle"\ncenter = [2000.0, 2000.0]\nradius = 150.0\n'
            + "known = false\n",
        )
    )
    assert world.robot.model == "p2de"
    assert world.path == CirclePath((0.0, 2000.0), 2000.0, -90.0, 360.0, 20.0)
    assert world.obstacles[0].shape == Circle(2000.0, 2000.0, 150.0)
    assert world.unforeseen_obstacles() == world.obstacles
    assert world.known_obstacles() == ()
    assert world.source == tmp_path / "w.toml"
    assert "radius = 150.0" in world.text


def test_every_path_kind(tmp_path: Path) -> None:
    (tmp_path / "ref.csv").write_text("0,0\n100,0\n")
    cases = {
        'kind = "line"\nfrom = [0, 0]\nto = [1000, 0]': LinePath((0.0, 0.0), (1000.0, 0.0)),
        'kind = "sine"\nfrom = [0, 0]\nheading_deg = 0\nlength = 4000\namplitude = 300\n'
        "wavelength = 2000": SinePath((0.0, 0.0), 0.0, 4000.0, 300.0, 2000.0),
        'kind = "polyline"\npoints = [[0, 0], [1000, 0], [1000, 1000]]': PolylinePath(
            ((0.0, 0.0), (1000.0, 0.0), (1000.0, 1000.0))
        ),
        'kind = "csv"\nfile = "ref.csv"\nspacing_mm = 10': CsvPath(
            (tmp_path / "ref.csv").resolve(), 10.0
        ),
        'kind = "plan"\ngoal = [5000, 0]': PlanPath((5000.0, 0.0)),
        'kind = "circle"\ncenter = [0, 1000]\nradius = 1000\nstart_deg = 0\nsweep_deg = -180': (
            CirclePath((0.0, 1000.0), 1000.0, 0.0, -180.0)
        ),
    }
    for body, expected in cases.items():
        assert load_world(_write(tmp_path, ROBOT + "[path]\n" + body + "\n")).path == expected


def test_every_obstacle_kind_and_defaults(tmp_path: Path) -> None:
    world = load_world(
        _write(
            tmp_path,
            '[[obstacles]]\nkind = "box"\nmin = [1000, -100]\nmax = [1200, 100]\n'
            '[[obstacles]]\nkind = "polygon"\npoints = [[2000, 0], [2200, 0], [2100, 150]]\n'
            'name = "tri"\n'
            '[[obstacles]]\nkind = "wall"\nfrom = [0, 3000]\nto = [3000, 3000]\nthickness = 20\n',
        )
    )
    assert world.robot.model == "p2de" and world.robot.x_mm == 0.0  # [robot] is optional
    assert world.path is None
    box, tri, wall = world.obstacles
    assert box.shape == Box(1000.0, -100.0, 1200.0, 100.0)
    assert box.known and box.name == "obstacles[0]" and box.index == 0
    assert tri.name == "tri" and isinstance(tri.shape, Polygon)
    assert isinstance(wall.shape, Polygon) and wall.kind == "wall"
    assert point_in_shape(wall.shape, 1500.0, 3009.0)
    assert not point_in_shape(wall.shape, 1500.0, 3011.0)


@pytest.mark.parametrize(
    "name", ["circle_obstacles", "line_box", "sonar_wall", "bench_20_obstacles"]
)
def test_example_worlds_load(name: str) -> None:
    world = load_world(WORLDS / f"{name}.toml")
    assert world.obstacles


def test_example_circle_world_has_unforeseen_obstacles_inside_and_outside() -> None:
    world = load_world(WORLDS / "circle_obstacles.toml")
    assert isinstance(world.path, CirclePath)
    cx, cy = world.path.center_xy
    radii = []
    for o in world.unforeseen_obstacles():
        assert isinstance(o.shape, Circle | Box | Polygon)
        pts = [(o.shape.x_mm, o.shape.y_mm)] if isinstance(o.shape, Circle) else None
        if pts:
            radii.append(((pts[0][0] - cx) ** 2 + (pts[0][1] - cy) ** 2) ** 0.5)
    assert min(radii) < world.path.radius_mm < max(radii)


@pytest.mark.parametrize(
    ("text", "where", "what"),
    [
        (ROBOT + "colour = 1\n", "robot.colour", "unknown key"),
        ('[robot]\nmodel = "r2d2"\n', "robot.model", "unknown robot model"),
        ("[robot]\nstart = [0, 0]\n", "robot.start", "list of 3"),
        ('[robot]\nstart = [0, "a", 0]\n', "robot.start[1]", "must be a number"),
        ("[robot]\nstart = [0, true, 0]\n", "robot.start[1]", "must be a number"),
        ("[simulation]\nx = 1\n", "simulation", "unknown table"),
        ('[path]\nkind = "spiral"\n', "path.kind", "unknown path kind"),
        ("[path]\nradius = 3\n", "path.kind", "missing field"),
        ('[path]\nkind = "circle"\ncenter = [0, 0]\n', "path.radius", "missing field"),
        ('[path]\nkind = "circle"\ncenter = [0, 0]\nradius = -1\n', "path.radius", "> 0"),
        ('[path]\nkind = "line"\nfrom = [0, 0]\nto = [0, 0]\n', "path.to", "distinct"),
        ('[path]\nkind = "line"\nfrom = [0, 0]\nto = [1, 0]\nspeed = 3\n', "path.speed", "unknown"),
        (
            '[path]\nkind = "line"\nfrom = [0, 0]\nto = [1, 0]\nspacing_mm = 0\n',
            "path.spacing_mm",
            "> 0",
        ),
        ('[path]\nkind = "polyline"\npoints = [[0, 0]]\n', "path.points", "at least 2"),
        ('[path]\nkind = "csv"\nfile = "nope.csv"\n', "path.file", "no such file"),
        ('[path]\nkind = "plan"\ngoal = ["x", 0]\n', "path.goal[0]", "must be a number"),
        (
            '[[obstacles]]\nkind = "circle"\ncenter = [900, 0]\nradius = 0\n',
            "obstacles[0].radius",
            "> 0",
        ),
        (
            '[[obstacles]]\nkind = "circle"\ncenter = [900, 0]\nradius = 5\n'
            '[[obstacles]]\nkind = "circle"\nradius = 5\n',
            "obstacles[1].center",
            "missing field",
        ),
        (
            '[[obstacles]]\nkind = "circle"\ncenter = [900, "0"]\nradius = 5\n',
            "obstacles[0].center[1]",
            "must be a number",
        ),
        (
            '[[obstacles]]\nkind = "polygon"\npoints = [[900, 0], [1000, 0]]\n',
            "obstacles[0].points",
            "at least 3",
        ),
        (
            '[[obstacles]]\nkind = "polygon"\npoints = [[900, 0], [1000, 0], [1100, 0]]\n',
            "obstacles[0].points",
            "zero area",
        ),
        (
            '[[obstacles]]\nkind = "box"\nmin = [900, 0]\nmax = [900, 100]\n',
            "obstacles[0].max",
            "must exceed min",
        ),
        (
            '[[obstacles]]\nkind = "wall"\nfrom = [900, 0]\nto = [900, 0]\nthickness = 5\n',
            "obstacles[0].to",
            "zero length",
        ),
        (
            '[[obstacles]]\nkind = "wall"\nfrom = [900, 0]\nto = [900, 90]\nthickness = 0\n',
            "obstacles[0].thickness",
            "> 0",
        ),
        ('[[obstacles]]\nkind = "blob"\n', "obstacles[0].kind", "unknown obstacle kind"),
        (
            '[[obstacles]]\nkind = "circle"\ncenter = [900, 0]\nradius = 5\nknown = "no"\n',
            "obstacles[0].known",
            "true or false",
        ),
        (
            '[[obstacles]]\nkind = "circle"\ncenter = [900, 0]\nradius = 5\nheight = 2\n',
            "obstacles[0].height",
            "unknown key",
        ),
        ("obstacles = 3\n", "obstacles", "array of tables"),
    ],
)
def test_bad_worlds_name_table_and_field(tmp_path: Path, text: str, where: str, what: str) -> None:
    message = _error(tmp_path, text)
    assert f": {where}: " in message
    assert what in message


def test_a_typo_is_reported_as_an_unknown_key_with_the_fields_expected(tmp_path: Path) -> None:
    message = _error(tmp_path, '[[obstacles]]\nkind = "circle"\ncenter = [900, 0]\nraduis = 5\n')
    assert ": obstacles[0].raduis: unknown key" in message
    assert "center, radius, known, name" in message


def test_robot_starting_inside_an_obstacle_is_refused(tmp_path: Path) -> None:
    # The body reaches 210 mm ahead: a box whose face is at 205 mm overlaps it.
    message = _error(
        tmp_path,
        ROBOT + '[[obstacles]]\nkind = "box"\nmin = [205, -50]\nmax = [400, 50]\n'
        '[[obstacles]]\nkind = "circle"\ncenter = [0, 400]\nradius = 190\nname = "post"\n',
    )
    assert "robot.start" in message and "obstacles[0]" in message
    message = _error(
        tmp_path, ROBOT + '[[obstacles]]\nkind = "circle"\ncenter = [0, 400]\nradius = 190\n'
    )
    assert "robot.start" in message and "obstacles[0]" in message
    # Just clear of the front (210 mm) is fine.
    load_world(
        _write(tmp_path, ROBOT + '[[obstacles]]\nkind = "box"\nmin = [211, -50]\nmax = [400, 50]\n')
    )


def test_bad_toml_syntax_names_the_line(tmp_path: Path) -> None:
    message = _error(tmp_path, ROBOT + "[path\nkind = 1\n")
    assert "invalid TOML" in message and "line 4" in message


def test_missing_file() -> None:
    with pytest.raises(WorldError, match="cannot read world file"):
        load_world(Path("no-such-dir") / "w.toml")


def test_world_error_is_a_value_error() -> None:
    with pytest.raises(ValueError):
        parse_world("[robot]\nmodel = 3\n", Path("x.toml"))


_VALUES = [
    "1",
    "-1",
    "0",
    "250.5",
    '"x"',
    '"circle"',
    '"box"',
    '"polygon"',
    '"wall"',
    "true",
    "[]",
    "[1, 2]",
    "[900, 900]",
    "[1, 2, 3]",
    '[1, "a"]',
    "[[0, 0], [1, 0], [0, 1]]",
    "nan",
    "inf",
]
_KEYS = [
    "kind",
    "center",
    "radius",
    "min",
    "max",
    "points",
    "from",
    "to",
    "thickness",
    "known",
    "name",
    "bogus",
]


@settings(max_examples=150, deadline=None)
@given(st.lists(st.tuples(st.sampled_from(_KEYS), st.sampled_from(_VALUES)), max_size=6))
def test_any_obstacle_table_loads_or_fails_with_world_error(fields: list[tuple[str, str]]) -> None:
    seen: dict[str, str] = dict(fields)  # TOML forbids duplicate keys: keep the last
    text = "[[obstacles]]\n" + "".join(f"{k} = {v}\n" for k, v in seen.items())
    try:
        world = parse_world(text, Path("fuzz.toml"))
    except WorldError as exc:
        assert str(exc).startswith("fuzz.toml: ")
    else:
        assert len(world.obstacles) == 1
