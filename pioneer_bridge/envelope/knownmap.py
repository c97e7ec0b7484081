"""The known map: which sonar echoes the world's known obstacles explain.

The planner routes the reference around the obstacles of the map (``known = true`` in a world
file); the avoidance controller is for the ones it did not know (paper section 2). A sonar,
though, cannot tell them apart: in a passage between two known obstacles, or past a known wall
nearer than the supervisor's switching distance, every reading would switch to avoidance, and
each echo's arc across the 30° beam would spread the obstacles' edges into the gap between them
(docs/envelope.md, "Lossy links and narrow passages").

An echo at range r, fired from a transducer along direction a, is *explained* when some ray of
its beam meets a known obstacle's boundary at a range within ``tolerance_mm`` of r: the sound
plausibly came back from that surface. A shorter echo is something nearer than the map knows
of; a longer one came from beyond the known surface (that surface faced the sound at a grazing
angle): neither is explained. A reading with no echo explains itself (nothing there).

What uses it:

- the sonar memory keeps, of an explained echo's arc, only the points whose rays meet the known
  surface at r +- ``tolerance_mm``, each placed where its ray meets that surface (`place_echo`):
  the surface where it is, not smeared across the beam nor bulging in front of a round one;
- the navigator may leave explained readings out of the track/avoid switch and of the avoidance
  inputs (the controller's ``[supervisor] known_map``): the reference already keeps clear of
  those obstacles, and the envelope still guards the body against them.

Odometry drift moves the map against the robot's estimate; a drift beyond the tolerance makes
echoes unexplained again, which is the cautious direction (the full arc, avoidance as before).
Pure: numpy and the shared world model's ray caster (``sim.geometry.ShapeSet``).
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
import numpy.typing as npt

from sim.geometry import Shape, ShapeSet

__all__ = ["KnownMap"]

FloatArray = npt.NDArray[np.float64]
BoolArray = npt.NDArray[np.bool_]


class KnownMap:
    """The known obstacles (world frame, mm), asked along sonar rays."""

    def __init__(self, shapes: Sequence[Shape], tolerance_mm: float) -> None:
        if not (math.isfinite(tolerance_mm) and tolerance_mm >= 0.0):
            raise ValueError(f"KnownMap tolerance_mm must be >= 0, got {tolerance_mm!r}")
        self.tolerance_mm = float(tolerance_mm)
        self._shapes = ShapeSet(shapes)

    def __len__(self) -> int:
        return len(self._shapes)

    def ranges_mm(self, ox_mm: float, oy_mm: float, angles_rad: FloatArray) -> FloatArray:
        """Range from (ox, oy) to the first known boundary along each direction (inf: none)."""
        n = angles_rad.shape[0]
        if not len(self._shapes) or n == 0:
            return np.full(n, np.inf)
        rng, _, _ = self._shapes.cast_cos(np.full(n, float(ox_mm)), np.full(n, float(oy_mm)),
                                          np.asarray(angles_rad, dtype=float))
        return rng

    def place_echo(self, ox_mm: float, oy_mm: float, angles_rad: FloatArray,
                   range_mm: float) -> tuple[BoolArray, FloatArray]:
        """Which of the rays meet a known boundary at ``range_mm`` +- the tolerance, and how far
        along each of those the echo's point goes: on the known surface, all moved nearer by as
        much as the echo is nearer than the surface's nearest such ray (odometry drift), never
        farther."""
        hits = self.ranges_mm(ox_mm, oy_mm, angles_rad)
        on = np.abs(hits - float(range_mm)) <= self.tolerance_mm
        surface = hits[on]
        if not surface.shape[0]:
            return on, surface
        return on, surface + min(0.0, float(range_mm) - float(surface.min()))
