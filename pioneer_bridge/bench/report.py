"""results.json, the per-controller table, and the list of runs that miss the goals.

The table aggregates the results.json rows only, so anyone can recompute it from the file, with
the runs that could not run (``end_reason`` "error" in details.json) set apart:

- errors: runs that could not run (a bad reference, a defect), counted against no controller:
  their rows are all null, and no other column counts them;
- completion: completed runs / runs that ran; contacts: sum of contact episodes, in how many of
  the runs that ran;
- avoidance: sum of avoided / sum of encountered unforeseen obstacles;
- RMS: mean over runs of the free-stretch RMS (the worst run beside it), max: the largest max;
- %: 100 x mean RMS / 511 mm; rejoin: the worst run's worst episode; clearance: the smallest;
- time: mean time over completed runs; switches/m: mean over runs;
- abs dv/dt: mean over runs of the mean |dv/dt| in mm/s^2 (from details.json, not results.json).
"""

from __future__ import annotations

import json
import math
from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from pioneer_bridge.bench.metrics import BODY_LENGTH_MM, RESULT_KEYS

GOAL_RMS_MM = 25.0
GOAL_REJOIN_MM = 1500.0
GOAL_CLEARANCE_MM = 100.0


def _finite_or_none(value: Any) -> Any:
    if isinstance(value, float) and not math.isfinite(value):
        return None
    return value


def write_results(path: Path, rows: Sequence[dict[str, Any]]) -> Path:
    """DIR/results.json: a list of rows with exactly :data:`RESULT_KEYS`."""
    clean = []
    for row in rows:
        if tuple(row) != RESULT_KEYS:
            raise ValueError(f"results row for {row.get('scenario')!r} has keys {list(row)}")
        clean.append({k: _finite_or_none(v) for k, v in row.items()})
    path.write_text(json.dumps(clean, indent=1) + "\n", encoding="utf-8")
    return path


@dataclass(frozen=True, slots=True)
class ControllerSummary:
    """One table row: a controller's aggregates over a suite."""

    controller: str
    runs: int
    completed: int
    contacts: int
    runs_with_contact: int
    encountered: int
    avoided: int
    rms_mean_mm: float | None
    rms_worst_mm: float | None
    max_mm: float | None
    rejoin_worst_mm: float | None
    min_clearance_mm: float | None
    time_mean_s: float | None
    switches_per_m: float | None
    errors: int
    accel_mm_s2: float | None = None

    @property
    def ran(self) -> int:
        """Runs that ran: every run but the errors."""
        return self.runs - self.errors

    @property
    def avoidance_rate(self) -> float | None:
        """Avoided / encountered over the suite."""
        return self.avoided / self.encountered if self.encountered else None

    @property
    def tracking_error_pct(self) -> float | None:
        """100 x mean RMS / body length."""
        return None if self.rms_mean_mm is None else 100.0 * self.rms_mean_mm / BODY_LENGTH_MM


def _vals(rows: Iterable[dict[str, Any]], key: str) -> list[float]:
    return [float(r[key]) for r in rows if r.get(key) is not None]


def summarize(
    rows: Sequence[dict[str, Any]],
    errors: dict[str, int] | None = None,
    accel: dict[str, float] | None = None,
) -> list[ControllerSummary]:
    """One summary per controller, in first-seen order. ``errors``: per controller, how many of
    its rows are runs that could not run (all null, not completed); ``accel``: mean |dv/dt| per
    controller. Neither is a results.json key."""
    order: list[str] = []
    for r in rows:
        if r["controller"] not in order:
            order.append(r["controller"])
    out = []
    for name in order:
        mine = [r for r in rows if r["controller"] == name]
        rms = _vals(mine, "rms_mm")
        done = [r for r in mine if r["completed"]]
        times = _vals(done, "time_s")
        sw = _vals(mine, "switches_per_m")
        out.append(
            ControllerSummary(
                controller=name,
                runs=len(mine),
                completed=len(done),
                contacts=int(sum(_vals(mine, "contacts"))),
                runs_with_contact=sum(1 for r in mine if (r.get("contacts") or 0) > 0),
                encountered=int(sum(_vals(mine, "encountered"))),
                avoided=int(sum(_vals(mine, "avoided"))),
                rms_mean_mm=sum(rms) / len(rms) if rms else None,
                rms_worst_mm=max(rms) if rms else None,
                max_mm=max(_vals(mine, "max_mm"), default=None),
                rejoin_worst_mm=max(_vals(mine, "rejoin_mm"), default=None),
                min_clearance_mm=min(_vals(mine, "min_clearance_mm"), default=None),
                time_mean_s=sum(times) / len(times) if times else None,
                switches_per_m=sum(sw) / len(sw) if sw else None,
                errors=(errors or {}).get(name, 0),
                accel_mm_s2=(accel or {}).get(name),
            )
        )
    return out


def _f(value: float | None, fmt: str) -> str:
    return "n/a" if value is None else format(value, fmt)


TABLE_HEADER = (
    "controller",
    "complete",
    "errors",
    "contacts",
    "avoided",
    "RMS mm (worst)",
    "max mm",
    "err %",
    "rejoin mm",
    "clear mm",
    "time s",
    "sw/m",
    "abs dv/dt",
)


def table_rows(summaries: Sequence[ControllerSummary]) -> list[tuple[str, ...]]:
    """The table's cells, one tuple per controller."""
    out: list[tuple[str, ...]] = []
    for s in summaries:
        rate = s.avoidance_rate
        avoided = "n/a" if rate is None else f"{100 * rate:.0f} % ({s.avoided}/{s.encountered})"
        complete = f"{100 * s.completed / s.ran:.0f} % ({s.completed}/{s.ran})" if s.ran else "n/a"
        out.append(
            (
                s.controller,
                complete,
                str(s.errors),
                _contacts(s),
                avoided,
                f"{_f(s.rms_mean_mm, '.1f')} ({_f(s.rms_worst_mm, '.1f')})",
                _f(s.max_mm, ".0f"),
                _f(s.tracking_error_pct, ".1f"),
                _f(s.rejoin_worst_mm, ".0f"),
                _f(s.min_clearance_mm, ".0f"),
                _f(s.time_mean_s, ".1f"),
                _f(s.switches_per_m, ".2f"),
                _f(s.accel_mm_s2, ".0f"),
            )
        )
    return out


def _contacts(s: ControllerSummary) -> str:
    """Contact episodes and the runs they happened in, e.g. "0", "3 in 2/20 runs"."""
    if not s.contacts:
        return "0"
    return f"{s.contacts} in {s.runs_with_contact}/{s.ran} runs"


TABLE_NOTE = (
    "complete: completed / runs that ran; errors: runs that could not run (an internal error, "
    "not the controller's), left out of every other column"
)


def format_table(summaries: Sequence[ControllerSummary], markdown: bool = False) -> str:
    """The terminal table (or a Markdown table for the notes), with :data:`TABLE_NOTE` below."""
    rows = [TABLE_HEADER, *table_rows(summaries)]
    if markdown:
        lines = ["| " + " | ".join(rows[0]) + " |", "|" + "---|" * len(rows[0])]
        lines += ["| " + " | ".join(r) + " |" for r in rows[1:]]
        return "\n".join([*lines, "", TABLE_NOTE])
    widths = [max(len(r[i]) for r in rows) for i in range(len(rows[0]))]
    fmt = "  ".join(f"{{:<{w}}}" for w in widths)
    lines = [fmt.format(*rows[0]), fmt.format(*("-" * w for w in widths))]
    lines += [fmt.format(*r) for r in rows[1:]]
    return "\n".join([*lines, TABLE_NOTE])


def shortfalls(row: dict[str, Any], rejoined: bool = True) -> dict[str, str]:
    """How one run misses the goals, goal by goal (empty when it meets them all): completion,
    contacts, avoidance, RMS <= 25 mm, rejoining within 1.5 m, clearance >= 100 mm."""
    out: dict[str, str] = {}
    if not row["completed"]:
        out["completion"] = "not completed"
    if row.get("contacts"):
        out["contacts"] = f"{row['contacts']} contact(s)"
    rate = row.get("avoidance_rate")
    if rate is not None and rate < 1.0:
        out["avoidance"] = f"avoided {row['avoided']}/{row['encountered']}"
    rms = row.get("rms_mm")
    if rms is not None and rms > GOAL_RMS_MM:
        out["RMS"] = f"RMS {rms:.1f} mm > {GOAL_RMS_MM:g}"
    rejoin = row.get("rejoin_mm")
    if not rejoined:
        out["rejoin"] = "never rejoined after an avoidance"
    elif rejoin is not None and rejoin > GOAL_REJOIN_MM:
        out["rejoin"] = f"rejoin {rejoin:.0f} mm > {GOAL_REJOIN_MM:g}"
    clearance = row.get("min_clearance_mm")
    if clearance is not None and clearance < GOAL_CLEARANCE_MM:
        out["clearance"] = f"clearance {clearance:.0f} mm < {GOAL_CLEARANCE_MM:g}"
    return out


def envelope_lines(results: Sequence[Any]) -> list[str]:
    """Per controller: the distribution of the runs' minimum clearance (minimum, 5th percentile,
    median) and the envelope's interventions per metre driven (cycles in which it changed the
    command, over the distance of every run that ran)."""
    import numpy as np

    order = list(dict.fromkeys(r.row["controller"] for r in results))
    out = ["controller    min clearance mm: min / p5 / median    envelope interventions per m"]
    for name in order:
        mine = [r for r in results if r.row["controller"] == name and r.metrics is not None]
        clear = np.array([r.row["min_clearance_mm"] for r in mine
                          if r.row.get("min_clearance_mm") is not None], dtype=float)
        metres = sum(r.metrics.distance_m for r in mine)
        counted = [r.interventions for r in mine if r.interventions is not None]
        if len(clear):
            dist = (f"{clear.min():.0f} / {np.percentile(clear, 5):.0f} / "
                    f"{np.median(clear):.0f}")
        else:
            dist = "n/a (no obstacle near the path)"
        rate = (f"{sum(counted) / metres:.2f}" if counted and metres > 0 else "n/a")
        out.append(f"{name:<13} {dist:<38} {rate}")
    return out


def slip_line(results: Sequence[Any]) -> str | None:
    """--hil: how often the emulator's clock slipped because its host fell behind (None if it
    never did, or in-process)."""
    slipped = [r.emulator_slipped_s for r in results if r.emulator_slipped_s]
    if not slipped:
        return None
    return (f"the emulator's clock slipped in {len(slipped)} of {len(results)} runs, "
            f"{sum(slipped):.2f} s of robot time in all, at most {max(slipped):.2f} s in one: "
            f"its host did not run it on time, and the robot's world stopped meanwhile")


def write_details(path: Path, results: Sequence[Any]) -> Path:
    """DIR/details.json: per run, what results.json leaves out (end reason, rejoined, detours,
    files)."""
    out = []
    for r in results:
        m = r.metrics
        out.append(
            {
                "scenario": r.row["scenario"],
                "controller": r.row["controller"],
                "end_reason": r.end_reason,
                "error": r.error,
                "cycles": r.cycles,
                "wall_s": round(r.wall_s, 3),
                "emulator_contacts": r.sim_contacts,
                "rejoined": None if m is None else m.rejoined,
                "distance_m": None if m is None else round(m.distance_m, 3),
                "free_cycles": None if m is None else m.free_cycles,
                "mean_abs_accel_mm_s2": None
                if m is None
                else _finite_or_none(m.mean_abs_accel_mm_s2),
                "envelope_interventions": r.interventions,
                "detours": r.detours,
                "emulator_slipped_s": r.emulator_slipped_s,
                "log": r.log_path,
                "figure": r.png_path,
            }
        )
    path.write_text(json.dumps(out, indent=1) + "\n", encoding="utf-8")
    return path
