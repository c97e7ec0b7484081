"""`pioneer-bridge tune`: search a controller's breakpoints and speeds on a training suite.

The search space is a small TOML file whose ``[space]`` table names keys of the controller
TOML (``pioneer_bridge/control/configs/default.toml`` shows them) and their ranges::

    [space]
    "tracking.v_mm_s.Max[2]" = [200.0, 240.0]   # the peak of the tracking speed's Max label
    "supervisor.enter_mm" = [300.0, 450.0]

    [space.cruise]                                # one value written to several keys
    keys = ["tracking.v_mm_s.range[1]", "tracking.v_mm_s.Max[3]"]
    range = [240.0, 300.0]

A key is the dotted path of tables down to a value, as the TOML file nests them; ``[i]`` picks
element ``i`` of an array, counted from 0 as written, so in ``Max = ["trimf", 160.0, 240.0,
240.0]`` ``Max[1]`` is the left foot (160) and ``Max[2]`` the peak. A key whose value is an
integer in the base configuration (``search.c3``) is searched over integers.

Each trial writes a candidate configuration and runs it on every world of the training suite
(the random suite with ``--seed`` and ``--n``), on the local pool or a Dask cluster. A trial is
*feasible* when every run completes with no contact and a minimum clearance of at least
``clearance_mm``; the sampler (optuna's TPE, seeded) gets these as constraints
(``Trial.set_constraint``), so it learns where the feasible region lies. The objective,
to minimise, is::

    J = mean RMS / mean RMS of the base + mean time / mean time of the base

over the training worlds (RMS: free-stretch cross-track RMS; time: each run's duration, which
is the time to goal when it completed; both as docs/benchmark.md defines them), so the base
scores 2 and a 10 % cut in either term is worth the same. The base itself is evaluated first
(the reference of J) and handed to the sampler as its first trial when it lies in the space.
A candidate that the configuration loader refuses (a label's breakpoints out of order, say)
is pruned. The best feasible trial is written as a full controller TOML that `run --controller`
and `bench --controllers` accept.
"""

from __future__ import annotations

import copy
import json
import re
import time
import tomllib
import warnings
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from pioneer_bridge.bench.jobs import Job, JobResult
from pioneer_bridge.bench.report import format_table, summarize, write_results
from pioneer_bridge.bench.suites import random_suite
from pioneer_bridge.control.config import BUILTIN_CONFIGS, _builtin_text, _merge, config_from_dict
from pioneer_bridge.errors import ConfigError
from pioneer_bridge.tomltext import toml_key, toml_value

INSTALL_HINT = "pip install 'pioneer-bridge[tune]'"
DEFAULT_CLEARANCE_MM = 100.0
#: The trial constraints given to optuna (``Trial.set_constraint``; feasible when all are <= 0).
CONSTRAINTS = ("contacts", "clearance_shortfall_mm", "incomplete_runs")

KeyPath = tuple[str | int, ...]
_SEGMENT = re.compile(r"[A-Za-z_][A-Za-z0-9_-]*")
_INDEX = re.compile(r"\[(\d+)\]$")


class SpaceError(ConfigError):
    """The search space file is refused; the message names the file and the key."""


class ExtraMissing(RuntimeError):
    """optuna is not installed (the ``tune`` extra)."""


# --- keys and documents ----------------------------------------------------------------------


def parse_key(text: str) -> KeyPath:
    """``"tracking.v_mm_s.Max[2]"`` -> ``("tracking", "v_mm_s", "Max", 2)`` (ValueError)."""
    index: int | None = None
    m = _INDEX.search(text)
    if m:
        index, text = int(m.group(1)), text[: m.start()]
    parts = text.split(".")
    if not all(_SEGMENT.fullmatch(p) for p in parts):
        raise ValueError("expected table.key or table.key[i] (names of the controller TOML)")
    return (*parts, index) if index is not None else tuple(parts)


def key_text(path: KeyPath) -> str:
    """The written form of a key path (inverse of :func:`parse_key`)."""
    names = ".".join(str(p) for p in path if isinstance(p, str))
    return names + "".join(f"[{p}]" for p in path if isinstance(p, int))


def get_value(doc: dict[str, Any], path: KeyPath) -> Any:
    """The value at ``path`` (KeyError naming the first step that is not there)."""
    node: Any = doc
    for depth, step in enumerate(path):
        where = key_text(path[:depth]) or "the top level"
        if isinstance(step, int):
            if not isinstance(node, list) or step >= len(node):
                raise KeyError(f"{where} has no element [{step}]")
        elif not isinstance(node, dict) or step not in node:
            known = ", ".join(node) if isinstance(node, dict) else "not a table"
            raise KeyError(f"{where} has no key {step!r} (has: {known})")
        node = node[step]
    return node


def set_value(doc: dict[str, Any], path: KeyPath, value: float | int) -> None:
    """Write ``value`` at ``path`` (which must exist)."""
    parent = get_value(doc, path[:-1])
    parent[path[-1]] = value


def base_document(base: str) -> dict[str, Any]:
    """The full TOML document of "default", "paper" or a controller TOML file (with its base)."""
    if base in BUILTIN_CONFIGS:
        return tomllib.loads(_builtin_text(base))
    path = Path(base)
    try:
        data = tomllib.loads(path.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, tomllib.TOMLDecodeError) as exc:
        raise ConfigError(f"--base {base}: {exc}") from None
    parent = data.pop("base", None)
    if parent is not None:
        if parent not in BUILTIN_CONFIGS:
            raise ConfigError(f"{path}: base: {parent!r} is not one of {BUILTIN_CONFIGS}")
        data = _merge(tomllib.loads(_builtin_text(parent)), data)
    config_from_dict(data, source=str(path))  # refuse a bad base now, not in trial 1
    return data


def toml_text(doc: dict[str, Any], header: Sequence[str] = ()) -> str:
    """``doc`` (tables of scalars and arrays, as a controller TOML holds) as TOML text."""
    lines = [f"# {h}" if h else "#" for h in header]

    def table(node: dict[str, Any], prefix: str) -> None:
        scalars = {k: v for k, v in node.items() if not isinstance(v, dict)}
        if prefix and (scalars or not node):
            lines.extend(["", f"[{prefix}]"])
        lines.extend(f"{toml_key(k)} = {toml_value(v)}" for k, v in scalars.items())
        for k, v in node.items():
            if isinstance(v, dict):
                table(v, f"{prefix}.{toml_key(k)}" if prefix else toml_key(k))

    table(doc, "")
    text = "\n".join(lines) + "\n"
    if tomllib.loads(text) != doc:  # the writer covers a subset of TOML: never write it wrong
        raise ValueError("the TOML writer does not round-trip this document")
    return text


# --- the search space ------------------------------------------------------------------------


@dataclass(frozen=True, slots=True)
class Dimension:
    """One searched value, written to one or more keys."""

    name: str
    keys: tuple[KeyPath, ...]
    low: float
    high: float
    integer: bool
    base_value: float | int

    @property
    def base_in_range(self) -> bool:
        """Whether the base configuration's value lies in [low, high]."""
        return self.low <= self.base_value <= self.high


def _number(value: Any) -> bool:
    return isinstance(value, int | float) and not isinstance(value, bool)


def _dimension(name: str, keys: list[Any], bounds: Any, doc: dict[str, Any], src: str) -> Dimension:
    where = f"{src}: space.{json.dumps(name)}"
    if not keys or not all(isinstance(k, str) for k in keys):
        raise SpaceError(f"{where}: keys must be a non-empty list of key strings")
    if not (isinstance(bounds, list) and len(bounds) == 2 and all(map(_number, bounds))):
        raise SpaceError(f"{where}: expected [low, high], got {bounds!r}")
    low, high = bounds
    if not low < high:
        raise SpaceError(f"{where}: empty range [{low}, {high}]")
    paths, values = [], []
    for k in keys:
        try:
            path = parse_key(k)
            value = get_value(doc, path)
        except (ValueError, KeyError) as exc:
            raise SpaceError(f"{where}: key {k!r}: {exc.args[0]}") from None
        if not _number(value):
            raise SpaceError(f"{where}: key {k!r} holds {value!r}, not a number")
        paths.append(path)
        values.append(value)
    integer = all(isinstance(v, int) for v in values)
    if integer and not all(isinstance(b, int) for b in bounds):
        raise SpaceError(f"{where}: the keys hold integers; give integer bounds, got {bounds!r}")
    return Dimension(name, tuple(paths), low, high, integer, values[0])


def load_space(path: Path, doc: dict[str, Any]) -> list[Dimension]:
    """The dimensions of the space file at ``path``, checked against the base document."""
    try:
        data = tomllib.loads(path.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, tomllib.TOMLDecodeError) as exc:
        raise SpaceError(f"{path}: {exc}") from None
    space = data.get("space")
    extra = sorted(set(data) - {"space"})
    if extra:
        raise SpaceError(f"{path}: unknown table or key {extra[0]!r} (only [space])")
    if not isinstance(space, dict) or not space:
        raise SpaceError(f"{path}: no [space] table naming keys and ranges")
    dims = []
    for name, spec in space.items():
        if isinstance(spec, dict):
            unknown = sorted(set(spec) - {"keys", "range"})
            if unknown:
                raise SpaceError(f"{path}: space.{name}: unknown key {unknown[0]!r}")
            dims.append(_dimension(name, spec.get("keys", []), spec.get("range"), doc, str(path)))
        else:
            dims.append(_dimension(name, [name], spec, doc, str(path)))
    return dims


def apply(doc: dict[str, Any], dims: Sequence[Dimension], values: dict[str, float | int],
          name: str) -> dict[str, Any]:
    """A copy of ``doc`` with every dimension's value written to its keys, named ``name``."""
    out = copy.deepcopy(doc)
    out["name"] = name
    for dim in dims:
        for path in dim.keys:
            set_value(out, path, values[dim.name])
    return out


# --- scoring ---------------------------------------------------------------------------------


@dataclass(frozen=True, slots=True)
class Score:
    """A configuration's aggregates over the training worlds."""

    runs: int
    completed: int
    contacts: int
    min_clearance_mm: float | None
    rms_mm: float | None
    time_s: float | None
    errors: int

    def violations(self, clearance_mm: float) -> list[float]:
        """The values of :data:`CONSTRAINTS` (feasible when all are <= 0)."""
        clear = 0.0 if self.min_clearance_mm is None else clearance_mm - self.min_clearance_mm
        return [float(self.contacts), clear, float(self.runs - self.completed)]

    def feasible(self, clearance_mm: float) -> bool:
        """No contact, every run completed, minimum clearance at least ``clearance_mm``."""
        return all(v <= 0 for v in self.violations(clearance_mm))

    def objective(self, ref: Score) -> float:
        """J = RMS / RMS of ``ref`` + time / time of ``ref`` (the module docstring)."""
        return _ratio(self.rms_mm, ref.rms_mm) + _ratio(self.time_s, ref.time_s)


def _ratio(value: float | None, ref: float | None) -> float:
    if value is None:
        return 10.0  # no free stretch or no run: far worse than the base's 1
    return value / ref if ref else value


def _mean(values: list[float]) -> float | None:
    return sum(values) / len(values) if values else None


def score(rows: Sequence[dict[str, Any]]) -> Score:
    """The :class:`Score` of one configuration's results.json rows.

    A run that could not run (its row all null) counts as not completed, so it makes the trial
    infeasible rather than vanish from the figures.
    """
    def values(key: str) -> list[float]:
        return [float(r[key]) for r in rows if r.get(key) is not None]

    return Score(
        runs=len(rows),
        completed=sum(1 for r in rows if r.get("completed") is True),
        contacts=int(sum(values("contacts"))),
        min_clearance_mm=min(values("min_clearance_mm"), default=None),
        rms_mm=_mean(values("rms_mm")),
        time_s=_mean(values("time_s")),
        errors=sum(1 for r in rows if r.get("time_s") is None),
    )


# --- the search ------------------------------------------------------------------------------

RunJobs = Callable[[list[Job]], list[JobResult]]


@dataclass
class TuneSettings:
    """What `tune` searches, where, and with what budget."""

    base: str
    space_path: Path
    out_dir: Path
    trials: int = 20
    seed: int = 1
    n: int = 5
    holdout_seed: int = 2
    holdout_n: int = 20
    sampler_seed: int = 0
    clearance_mm: float = DEFAULT_CLEARANCE_MM
    name: str = "tuned"
    log: Callable[[str], None] = field(default=print)


@dataclass(frozen=True, slots=True)
class TuneOutcome:
    """Where the tuned controller went, its trial, and the held-back comparison's table."""

    tuned_path: Path | None
    best_trial: int | None
    trials: list[dict[str, Any]]
    holdout_table: str | None
    wall_s: float


def _optuna() -> Any:
    try:
        import optuna
    except ImportError:
        raise ExtraMissing(f"tune needs optuna: {INSTALL_HINT}") from None
    optuna.logging.set_verbosity(optuna.logging.WARNING)
    warnings.filterwarnings("ignore", category=optuna.exceptions.ExperimentalWarning)
    return optuna


def _suite_jobs(worlds: Sequence[tuple[str, str]], controllers: Sequence[str]) -> list[Job]:
    return [
        Job(index=i * len(controllers) + j, scenario=name, world_path=path, controller=ctl,
            out_dir=None, write_log=False, plot="none")
        for i, (name, path) in enumerate(worlds)
        for j, ctl in enumerate(controllers)
    ]


def _describe(s: Score, clearance_mm: float) -> str:
    rms = "n/a" if s.rms_mm is None else f"{s.rms_mm:.1f} mm"
    clear = "n/a" if s.min_clearance_mm is None else f"{s.min_clearance_mm:.0f} mm"
    t = "n/a" if s.time_s is None else f"{s.time_s:.1f} s"
    verdict = "feasible" if s.feasible(clearance_mm) else "infeasible"
    return (f"RMS {rms}, time {t}, completed {s.completed}/{s.runs}, contacts {s.contacts}, "
            f"clearance {clear}: {verdict}")


def tune(settings: TuneSettings, run: RunJobs) -> TuneOutcome:
    """Run the search; write trials.json, tuned.toml and the held-back results under out_dir.

    ``run`` runs a list of jobs (the local pool or the cluster) and returns their results.
    """
    optuna = _optuna()
    t0 = time.perf_counter()
    if settings.holdout_seed == settings.seed:
        raise ConfigError(f"--holdout-seed must differ from --seed ({settings.seed})")
    for flag, value in (("--trials", settings.trials), ("--n", settings.n),
                        ("--holdout-n", settings.holdout_n)):
        if value < 1:
            raise ConfigError(f"{flag} must be at least 1, got {value}")
    doc = base_document(settings.base)
    dims = load_space(settings.space_path, doc)
    out = settings.out_dir
    trial_dir = out / "trials"
    trial_dir.mkdir(parents=True, exist_ok=True)
    suite = random_suite(settings.seed, settings.n, out / "train")
    train = [(sc.name, str(sc.world_path)) for sc in suite]
    log = settings.log

    def evaluate(controller: str) -> Score:
        return score([r.row for r in run(_suite_jobs(train, [controller]))])

    ref = evaluate(settings.base)
    log(f"base {settings.base} on {len(train)} training worlds (seed {settings.seed}): "
        f"{_describe(ref, settings.clearance_mm)}")
    scores: dict[int, Score] = {}

    def objective(trial: Any) -> float:
        values: dict[str, float | int] = {
            d.name: trial.suggest_int(d.name, int(d.low), int(d.high)) if d.integer
            else trial.suggest_float(d.name, float(d.low), float(d.high))
            for d in dims
        }
        candidate = apply(doc, dims, values, f"{settings.name}-trial-{trial.number}")
        try:
            config_from_dict(candidate, source=f"trial {trial.number}")
        except ConfigError as exc:
            log(f"trial {trial.number}: pruned, the loader refuses it: {exc}")
            raise optuna.TrialPruned(str(exc)) from None
        if all(values[d.name] == d.base_value for d in dims):
            s = ref  # the base: already run (and deterministic)
        else:
            path = trial_dir / f"trial-{trial.number:04d}.toml"
            path.write_text(toml_text(candidate), encoding="utf-8")
            s = evaluate(str(path))
        scores[trial.number] = s
        for key, violation in zip(CONSTRAINTS, s.violations(settings.clearance_mm), strict=True):
            trial.set_constraint(key, violation)
        value = s.objective(ref)
        log(f"trial {trial.number}: J {value:.3f}, {_describe(s, settings.clearance_mm)}")
        return value

    sampler = optuna.samplers.TPESampler(seed=settings.sampler_seed)
    study = optuna.create_study(direction="minimize", sampler=sampler)
    extra = 0
    if all(d.base_in_range for d in dims):
        study.enqueue_trial({d.name: d.base_value for d in dims})
        extra = 1
    study.optimize(objective, n_trials=settings.trials + extra)

    records, best = _records(study, scores, settings.clearance_mm)
    (out / "trials.json").write_text(json.dumps(records, indent=1) + "\n", encoding="utf-8")
    if best is None:
        log("no feasible trial: widen the space, raise --trials or lower --clearance-mm")
        return TuneOutcome(None, None, records, None, time.perf_counter() - t0)
    best_values = {d.name: best.params[d.name] for d in dims}
    tuned = apply(doc, dims, best_values, settings.name)
    header = _header(settings, dims, best, scores[best.number], ref)
    tuned_path = out / "tuned.toml"
    tuned_path.write_text(toml_text(tuned, header), encoding="utf-8")
    beaten = "" if any(best.params[d.name] != d.base_value for d in dims) else (
        " (the base itself: no trial beat it)")
    log(f"best: trial {best.number} (J {best.value:.3f}){beaten} -> {tuned_path}")
    table = holdout(settings, str(tuned_path), run)
    return TuneOutcome(tuned_path, best.number, records, table, time.perf_counter() - t0)


def _records(study: Any, scores: dict[int, Score],
             clearance_mm: float) -> tuple[list[dict[str, Any]], Any]:
    records, best = [], None
    for t in study.trials:
        s = scores.get(t.number)
        feasible = s is not None and s.feasible(clearance_mm)
        records.append({
            "trial": t.number,
            "state": t.state.name,
            "params": t.params,
            "objective": t.value,
            "feasible": feasible,
            "score": None if s is None else {
                "rms_mm": s.rms_mm, "time_s": s.time_s, "completed": s.completed,
                "runs": s.runs, "contacts": s.contacts, "min_clearance_mm": s.min_clearance_mm,
            },
        })
        if feasible and t.value is not None and (best is None or t.value < best.value):
            best = t
    return records, best


def _header(settings: TuneSettings, dims: Sequence[Dimension], best: Any, s: Score,
            ref: Score) -> list[str]:
    lines = [
        f"Written by `pioneer-bridge tune`: base {settings.base!r}, "
        f"space {settings.space_path.name},",
        f"{settings.trials} trials of {settings.n} random worlds (suite seed {settings.seed}), "
        f"TPE sampler seed {settings.sampler_seed}.",
        f"Trial {best.number}: J = {best.value:.3f} (the base: {ref.objective(ref):.3f}); "
        f"RMS {_fmt(s.rms_mm)} mm, time {_fmt(s.time_s)} s, "
        f"min clearance {_fmt(s.min_clearance_mm)} mm on the training worlds.",
        "Searched keys:",
    ]
    for d in dims:
        keys = ", ".join(key_text(k) for k in d.keys)
        lines.append(f"  {keys} = {best.params[d.name]!r} (base {d.base_value!r}, "
                     f"range [{d.low}, {d.high}])")
    return [*lines, ""]


def _fmt(value: float | None) -> str:
    return "n/a" if value is None else f"{value:.1f}"


def holdout(settings: TuneSettings, tuned: str, run: RunJobs) -> str:
    """Run the base and the tuned controller on the held-back seed; write and return the table."""
    hold_dir = settings.out_dir / "holdout"
    worlds = [(sc.name, str(sc.world_path))
              for sc in random_suite(settings.holdout_seed, settings.holdout_n, hold_dir)]
    results = run(_suite_jobs(worlds, [settings.base, tuned]))
    rows = [r.row for r in results]
    write_results(hold_dir / "results.json", rows)
    accel: dict[str, list[float]] = {}
    for r in results:
        if r.metrics is not None:
            accel.setdefault(r.row["controller"], []).append(r.metrics.mean_abs_accel_mm_s2)
    table = format_table(summarize(rows, accel={k: sum(v) / len(v) for k, v in accel.items()}))
    settings.log(f"\nheld-back suite: {len(worlds)} random worlds, seed {settings.holdout_seed}\n"
                 + table)
    return table
