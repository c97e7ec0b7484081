"""Which narrow passages of a stress-suite run were passed, by how much room they leave.

    .venv/bin/python benchmarks/stress_passages.py OUT_DIR

OUT_DIR is a ``pioneer-bridge bench --suite stress`` output folder with its run logs (the
default; not ``--no-logs``). Each passage is a pair of obstacles facing each other across the
reference (``passage-left-K`` / ``passage-right-K+1`` in the world file, written by
``pioneer_bridge.bench.stress``). Its room is the smaller of the two sides' spare: the
distance between obstacle and reference less half the body's width. A passage counts as
passed when its run completed, or when the run's last pose is nearer a reference sample
beyond the passage than one before it. Runs that ended more than a metre before a passage do
not count for it.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

from pioneer_bridge.bench.stress import ROBOT_MODEL, followed_reference, path_distance_mm
from pioneer_bridge.logs.reader import load_run
from protocol.robots import robot_params
from sim.geometry import bounding_circle
from sim.world import Obstacle, PolylinePath, load_world

# Room bands; the last one also takes the rare room just over 250 mm (rounding of the file).
BANDS_MM = ((100.0, 125.0), (125.0, 150.0), (150.0, 200.0), (200.0, 250.0))


def passages(world_path: Path) -> tuple[np.ndarray, list[tuple[float, int]]]:
    """The followed reference (N, 2) and each passage's (room mm, nearest reference sample)."""
    world = load_world(world_path)
    if not isinstance(world.path, PolylinePath):
        raise ValueError(f"{world_path}: not a stress world (its path is not a polyline)")
    ref = followed_reference([(float(x), float(y)) for x, y in world.path.points]).xy
    half = robot_params(ROBOT_MODEL).width_mm / 2.0
    pairs: dict[int, list[Obstacle]] = {}
    for o in world.obstacles:
        if o.name.startswith("passage-"):
            k = int(o.name.rsplit("-", 1)[1])
            pairs.setdefault(k - 1 if o.name.startswith("passage-right") else k, []).append(o)
    out = []
    for pair in pairs.values():
        room = min(path_distance_mm(o.shape, ref) for o in pair) - half
        cx = float(np.mean([bounding_circle(o.shape)[0] for o in pair]))
        cy = float(np.mean([bounding_circle(o.shape)[1] for o in pair]))
        out.append((room, int(np.argmin(np.hypot(ref[:, 0] - cx, ref[:, 1] - cy)))))
    return ref, out


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("out_dir", type=Path)
    args = parser.parse_args(argv)
    try:
        rows = json.loads((args.out_dir / "results.json").read_text())
    except (OSError, ValueError) as exc:
        print(f"{args.out_dir}: cannot read results.json: {exc}", file=sys.stderr)
        return 2
    tally = {band: [0, 0] for band in BANDS_MM}  # band -> [reached, passed]
    for row in rows:
        ref, found = passages(args.out_dir / "worlds" / f"{row['scenario']}.toml")
        last = None
        if not row["completed"]:
            log = args.out_dir / f"{row['scenario']}-{row['controller']}.mcap"
            end = load_run(log).cycles[-1]
            last = int(np.argmin(np.hypot(ref[:, 0] - end.x_mm, ref[:, 1] - end.y_mm)))
        for room, at in found:
            band = next((b for b in BANDS_MM if b[0] <= room < b[1]), BANDS_MM[-1])
            if last is not None and last < at - 50:  # ended more than 1 m before it
                continue
            tally[band][0] += 1
            tally[band][1] += int(last is None or last > at)
    print("room per side mm   passages reached   passed")
    for (lo, hi), (reached, passed) in tally.items():
        share = f"{100.0 * passed / reached:.0f} %" if reached else "n/a"
        print(f"{lo:.0f}-{hi:.0f}".ljust(19) + f"{reached}".ljust(19) + f"{passed} ({share})")
    return 0


if __name__ == "__main__":
    sys.exit(main())
