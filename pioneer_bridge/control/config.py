"""Controller configuration: "paper", "default" or a TOML file, validated; errors name the key.

A TOML file may start from a built-in one with ``base = "default"`` (or "paper") and override any
table or value; unknown keys are refused. The two built-ins live in ``configs/*.toml`` beside this
module, with a comment on every choice.
"""

from __future__ import annotations

import math
import tomllib
from dataclasses import dataclass
from importlib import resources
from pathlib import Path
from typing import Any

from pioneer_bridge.control.fuzzy import MF_KINDS, Term, Variable
from pioneer_bridge.errors import ConfigError

BUILTIN_CONFIGS = ("paper", "default")

#: Variables and their labels, fixed by the rule bases (docs/controller.md, Design choices).
TRACKING_VARS: dict[str, tuple[str, ...]] = {
    "eta_mm": ("near", "far"),
    "theta_a_deg": ("N", "Z", "P"),
    "phi_min_deg": ("N", "Z", "P"),
    "v_mm_s": ("Z", "Mm", "Max"),
    "w_deg_s": ("TR", "ZE", "TL"),
}
AVOIDANCE_VARS: dict[str, tuple[str, ...]] = {
    "right_mm": ("near", "medium", "far"),
    "front_mm": ("near", "medium", "far"),
    "left_mm": ("near", "medium", "far"),
    "v_mm_s": ("Z", "Mm", "Max"),
    "w_deg_s": ("TR", "ZE", "TL"),
}
TRACKING_INPUTS = ("eta_mm", "theta_a_deg", "phi_min_deg")
AVOIDANCE_INPUTS = ("right_mm", "front_mm", "left_mm")
OUTPUTS = ("v_mm_s", "w_deg_s")




@dataclass(frozen=True, slots=True)
class TrajectoryConfig:
    """Sampling and the continuity check (docs/controller.md, Public API)."""

    spacing_mm: float
    fillet_mm: float
    gap_factor: float
    max_turn_deg: float


@dataclass(frozen=True, slots=True)
class SearchConfig:
    """Closest-point search window (eqs 7, 11) and the re-search rule (docs/controller.md)."""

    c1: int
    c2: int
    c3: int
    research_mm: float
    refine: bool
    phi_continuous: bool


@dataclass(frozen=True, slots=True)
class SupervisorConfig:
    """Switching (eqs 13, 15) with hysteresis and minimum dwell."""

    enter_mm: float
    leave_mm: float
    min_dwell_cycles: int
    no_reading_mm: float
    # Also enter when the front group is within this time at the measured forward speed
    # (supervisor.py); 0 = off, the paper's fixed threshold only.
    ttc_s: float = 0.0
    # Leave out of the track/avoid switch the readings the known map explains (echoes from
    # obstacles the planner routed around, pioneer_bridge.envelope.knownmap); the avoidance
    # controller still sees them.
    known_map: bool = False
    # A passage: both side groups within passage_side_mm and the sonars straight ahead beyond
    # passage_ahead_mm; the robot tracks through it (supervisor.py). 0 = off.
    passage_ahead_mm: float = 0.0
    passage_side_mm: float = 0.0
    # In a passage, steer along the path's direction and toward the middle at this many deg/s per
    # mm off it (navigator.py); 0 = the tracking command unchanged.
    passage_centring: float = 0.0


@dataclass(frozen=True, slots=True)
class GroupsConfig:
    """Inclusive bearing intervals (deg, + = left) of the three sonar groups, docs/controller.md."""

    right_deg: tuple[float, float]
    front_deg: tuple[float, float]
    left_deg: tuple[float, float]


@dataclass(frozen=True, slots=True)
class PlannerConfig:
    """Occupancy grid and inflation of the planner (docs/controller.md, Public API)."""

    cell_mm: float
    margin_mm: float
    padding_mm: float
    # Prefer a clearance at which the sonar sees known obstacles beyond the supervisor's leave
    # distance (planner.py); margin_mm is then the fallback for passages too narrow for it.
    sonar_clearance: bool = False


@dataclass(frozen=True, slots=True)
class FuzzyConfig:
    """One fuzzy controller: inference kind, output samples, every variable's labels."""

    inference: str
    samples: int
    variables: tuple[Variable, ...]
    align_turn_speed: str | None = None  # tracking only: V_ts label of the eta-near turn rules

    def variable(self, name: str) -> Variable:
        """The variable called `name`."""
        return next(v for v in self.variables if v.name == name)


@dataclass(frozen=True, slots=True)
class ControllerConfig:
    """Everything the navigator needs; see configs/default.toml for the reasons of each value."""

    name: str
    robot_model: str
    trajectory: TrajectoryConfig
    search: SearchConfig
    supervisor: SupervisorConfig
    groups: GroupsConfig
    goal_tolerance_mm: float
    planner: PlannerConfig
    tracking: FuzzyConfig
    avoidance: FuzzyConfig


def _builtin_text(name: str) -> str:
    return resources.files("pioneer_bridge.control").joinpath(f"configs/{name}.toml").read_text()


def _merge(base: dict[str, Any], over: dict[str, Any]) -> dict[str, Any]:
    out = dict(base)
    for key, value in over.items():
        if isinstance(value, dict) and isinstance(out.get(key), dict):
            out[key] = _merge(out[key], value)
        else:
            out[key] = value
    return out


def load_controller_config(name_or_path: str | Path) -> ControllerConfig:
    """Load "paper", "default", or a TOML file (optionally ``base = "<builtin>"``)."""
    if isinstance(name_or_path, str) and name_or_path in BUILTIN_CONFIGS:
        data = tomllib.loads(_builtin_text(name_or_path))
        return config_from_dict(data, source=f"builtin:{name_or_path}")
    path = Path(name_or_path)
    if not path.is_file():
        raise ConfigError(
            f"controller config {str(name_or_path)!r}: not a built-in "
            f"({', '.join(BUILTIN_CONFIGS)}) and no such file"
        )
    try:
        data = tomllib.loads(path.read_text(encoding="utf-8"))
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"{path}: invalid TOML: {exc}") from exc
    except UnicodeDecodeError as exc:
        raise ConfigError(f"{path}: not UTF-8 text (byte {exc.start})") from None
    except OSError as exc:
        raise ConfigError(f"{path}: cannot read: {exc}") from None
    base = data.pop("base", None)
    if base is not None:
        if base not in BUILTIN_CONFIGS:
            raise ConfigError(f"{path}: base: {base!r} is not one of {BUILTIN_CONFIGS}")
        data = _merge(tomllib.loads(_builtin_text(base)), data)
    return config_from_dict(data, source=str(path))


class _Reader:
    """Typed access to one TOML table, remembering the key path for errors."""

    def __init__(self, source: str, table: dict[str, Any], where: str) -> None:
        self.source, self.table, self.where = source, table, where
        self.used: set[str] = set()

    def key(self, name: str) -> str:
        return f"{self.where}.{name}" if self.where else name

    def fail(self, name: str, why: str) -> ConfigError:
        return ConfigError(f"{self.source}: {self.key(name)}: {why}")

    def get(self, name: str) -> Any:
        if name not in self.table:
            raise self.fail(name, "missing")
        self.used.add(name)
        return self.table[name]

    def number(self, name: str, *, minimum: float | None = None, positive: bool = False) -> float:
        value = self.get(name)
        if (
            isinstance(value, bool)
            or not isinstance(value, int | float)
            or not math.isfinite(value)
        ):
            raise self.fail(name, f"expected a number, got {value!r}")
        if positive and value <= 0:
            raise self.fail(name, f"must be > 0, got {value!r}")
        if minimum is not None and value < minimum:
            raise self.fail(name, f"must be >= {minimum}, got {value!r}")
        return float(value)

    def integer(self, name: str, *, minimum: int) -> int:
        value = self.get(name)
        if isinstance(value, bool) or not isinstance(value, int) or value < minimum:
            raise self.fail(name, f"expected an integer >= {minimum}, got {value!r}")
        return value

    def optional_number(self, name: str, default: float, *, minimum: float) -> float:
        """A number key that may be absent (keys added after a configuration was fixed)."""
        return self.number(name, minimum=minimum) if name in self.table else default

    def optional_boolean(self, name: str, default: bool) -> bool:
        """A boolean key that may be absent (keys added after a configuration was fixed)."""
        return self.boolean(name) if name in self.table else default

    def boolean(self, name: str) -> bool:
        value = self.get(name)
        if not isinstance(value, bool):
            raise self.fail(name, f"expected true or false, got {value!r}")
        return value

    def pair(self, name: str) -> tuple[float, float]:
        value = self.get(name)
        ok = isinstance(value, list) and len(value) == 2
        if not ok or not all(isinstance(v, int | float) and not isinstance(v, bool) for v in value):
            raise self.fail(name, f"expected [low, high], got {value!r}")
        lo, hi = float(value[0]), float(value[1])
        if not lo < hi:
            raise self.fail(name, f"empty interval [{lo}, {hi}]")
        return lo, hi

    def sub(self, name: str) -> _Reader:
        value = self.get(name)
        if not isinstance(value, dict):
            raise self.fail(name, "expected a table")
        return _Reader(self.source, value, self.key(name))

    def done(self) -> None:
        extra = sorted(set(self.table) - self.used)
        if extra:
            raise self.fail(extra[0], "unknown key")


def _term(r: _Reader, label: str, lo: float, hi: float) -> Term:
    spec = r.get(label)
    kind_ok = isinstance(spec, list) and bool(spec) and isinstance(spec[0], str)
    if not kind_ok or spec[0] not in MF_KINDS:
        raise r.fail(label, f'expected ["trimf", a, b, c] or ["trapmf", a, b, c, d], got {spec!r}')
    kind, params = spec[0], spec[1:]
    if len(params) != MF_KINDS[kind] or not all(
        isinstance(p, int | float) and not isinstance(p, bool) for p in params
    ):
        raise r.fail(label, f"{kind} takes {MF_KINDS[kind]} numbers, got {params!r}")
    values = tuple(float(p) for p in params)
    if any(b < a for a, b in zip(values, values[1:], strict=False)):
        raise r.fail(label, f"breakpoints must not decrease, got {list(values)}")
    term = Term(label, kind, values)
    a, b, c, d = term.trapezoid()
    if b < lo or c > hi:
        raise r.fail(label, f"peak [{b}, {c}] lies outside the range [{lo}, {hi}]")
    return term


def _coverage_gap(var: Variable) -> float | None:
    """A point of the universe where no label has positive membership, if any."""
    import numpy as np

    from pioneer_bridge.control.fuzzy import trapezoid_membership

    xs = np.linspace(var.lo, var.hi, 1001)
    total = sum(trapezoid_membership(xs, *t.trapezoid()) for t in var.terms)
    bad = np.nonzero(np.asarray(total) <= 0.0)[0]
    return float(xs[bad[0]]) if bad.size else None


def _fuzzy(r: _Reader, wanted: dict[str, tuple[str, ...]], inputs: tuple[str, ...]) -> FuzzyConfig:
    inference = r.get("inference")
    if inference not in ("mamdani", "sugeno"):
        raise r.fail("inference", f'expected "mamdani" or "sugeno", got {inference!r}')
    samples = r.integer("samples", minimum=3)
    align: str | None = None
    if "align_turn_speed" in r.table or "eta_mm" in wanted:
        align = r.get("align_turn_speed")
        if align not in wanted["v_mm_s"]:
            raise r.fail("align_turn_speed", f"expected one of {wanted['v_mm_s']}, got {align!r}")
    variables = []
    for name in r.table:
        if name not in ("inference", "samples", "align_turn_speed") and name not in wanted:
            raise r.fail(name, f"unknown variable (expected one of {', '.join(wanted)})")
    for name, labels in wanted.items():
        vr = r.sub(name)
        lo, hi = vr.pair("range")
        if name == "v_mm_s" and lo < 0:
            raise vr.fail("range", f"negative speeds are refused (forward only), got {lo}")
        terms = tuple(_term(vr, label, lo, hi) for label in labels)
        vr.done()
        var = Variable(name, lo, hi, terms)
        if name in inputs:
            gap = _coverage_gap(var)
            if gap is not None:
                raise vr.fail("range", f"labels do not overlap: no label covers {gap:g}")
        variables.append(var)
    r.done()
    return FuzzyConfig(str(inference), samples, tuple(variables), align)


def config_from_dict(data: dict[str, Any], source: str = "<dict>") -> ControllerConfig:
    """Validate a parsed TOML document into a `ControllerConfig`."""
    top = _Reader(source, data, "")
    name = top.get("name")
    model = top.get("robot_model")
    if not isinstance(name, str) or not isinstance(model, str):
        raise top.fail("name", "name and robot_model must be strings")
    t = top.sub("trajectory")
    trajectory = TrajectoryConfig(
        spacing_mm=t.number("spacing_mm", positive=True),
        fillet_mm=t.number("fillet_mm", minimum=0.0),
        gap_factor=t.number("gap_factor", minimum=1.0),
        max_turn_deg=t.number("max_turn_deg", positive=True),
    )
    t.done()
    s = top.sub("search")
    search = SearchConfig(
        c1=s.integer("c1", minimum=1),
        c2=s.integer("c2", minimum=1),
        c3=s.integer("c3", minimum=0),
        research_mm=s.number("research_mm", positive=True),
        refine=s.boolean("refine"),
        phi_continuous=s.boolean("phi_continuous"),
    )
    s.done()
    u = top.sub("supervisor")
    supervisor = SupervisorConfig(
        enter_mm=u.number("enter_mm", positive=True),
        leave_mm=u.number("leave_mm", positive=True),
        min_dwell_cycles=u.integer("min_dwell_cycles", minimum=0),
        no_reading_mm=u.number("no_reading_mm", positive=True),
        ttc_s=u.optional_number("ttc_s", 0.0, minimum=0.0),
        known_map=u.optional_boolean("known_map", False),
        passage_ahead_mm=u.optional_number("passage_ahead_mm", 0.0, minimum=0.0),
        passage_side_mm=u.optional_number("passage_side_mm", 0.0, minimum=0.0),
        passage_centring=u.optional_number("passage_centring", 0.0, minimum=0.0),
    )
    if supervisor.leave_mm < supervisor.enter_mm:
        raise u.fail("leave_mm", f"must be >= enter_mm ({supervisor.enter_mm})")
    u.done()
    g = top.sub("groups")
    groups = GroupsConfig(g.pair("right_deg"), g.pair("front_deg"), g.pair("left_deg"))
    g.done()
    goal = top.sub("goal")
    tolerance = goal.number("tolerance_mm", positive=True)
    goal.done()
    pl = top.sub("planner")
    planner = PlannerConfig(
        cell_mm=pl.number("cell_mm", positive=True),
        margin_mm=pl.number("margin_mm", minimum=0.0),
        padding_mm=pl.number("padding_mm", minimum=0.0),
        sonar_clearance=pl.optional_boolean("sonar_clearance", False),
    )
    pl.done()
    tracking = _fuzzy(top.sub("tracking"), TRACKING_VARS, TRACKING_INPUTS)
    avoidance = _fuzzy(top.sub("avoidance"), AVOIDANCE_VARS, AVOIDANCE_INPUTS)
    top.done()
    return ControllerConfig(
        name=name,
        robot_model=model,
        trajectory=trajectory,
        search=search,
        supervisor=supervisor,
        groups=groups,
        goal_tolerance_mm=tolerance,
        planner=planner,
        tracking=tracking,
        avoidance=avoidance,
    )
