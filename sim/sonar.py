"""The sonar model: firing schedule, cone cast, noise and specular loss (docs/p2os.md §6.2, §6.3).

Timing: the sonars form arrays of eight (0-7 front ring, 8-15 rear ring). Each array fires one
sonar every 40 ms in its polling order (default 0..7 and 8..15; POLLING changes it), so a 100 ms
SIP carries the 2-3 readings completed since the last one. MobileSim instead reports every sonar
every cycle (§6.3); the emulator keeps the real timing so the daemon is tested against it.

Cone: each sonar is a cone (default 30°, MobileSim's field of view) sampled by ``rays`` rays,
31 by default: one a degree. A real beam is continuous, and its nearest echo is often a convex
corner pointing at the transducer. Between two rays such a corner is missed, and the reading
comes from the faces behind it: with rays 5° apart a box corner 216 mm away read 234 mm, with
1° a corner at 300 mm reads within 3 mm (tests/sim/test_sonar.py). A ray echoes from the first
surface it meets if the incidence angle there (between the ray and the surface normal) is at
most ``max_incidence_deg``; beyond it the sound reflects away (specular loss). The reading is
the nearest echo of the cone plus seeded Gaussian noise, clamped to 100 mm (blind zone: closer
objects read as the minimum) .. 5000 mm; no echo reads 5000 mm, the ARIA/MobileSim maximum (§6.3).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from sim.geometry import ShapeSet

ARRAY_SIZE = 8  # sonars per array (ARCOS: 1-8 array 1, 9-16 array 2, docs/p2os.md §3 POLLING)


@dataclass(frozen=True, slots=True)
class SonarConfig:
    """Parameters of the sonar model; the defaults follow docs/p2os.md §6.3."""

    cone_deg: float = 30.0
    rays: int = 31
    min_range_mm: float = 100.0
    max_range_mm: float = 5000.0
    noise_mm: float = 5.0
    max_incidence_deg: float = 60.0
    period_s: float = 0.040

    def __post_init__(self) -> None:
        if not 0.0 <= self.cone_deg < 180.0:
            raise ValueError(f"SonarConfig.cone_deg must be in [0, 180), got {self.cone_deg!r}")
        if self.rays < 1:
            raise ValueError(f"SonarConfig.rays must be >= 1, got {self.rays!r}")
        if not 0.0 <= self.min_range_mm < self.max_range_mm:
            raise ValueError("SonarConfig needs 0 <= min_range_mm < max_range_mm")
        if self.noise_mm < 0.0:
            raise ValueError(f"SonarConfig.noise_mm must be >= 0, got {self.noise_mm!r}")
        if not 0.0 <= self.max_incidence_deg <= 90.0:
            raise ValueError("SonarConfig.max_incidence_deg must be in [0, 90]")
        if not self.period_s > 0.0:
            raise ValueError(f"SonarConfig.period_s must be > 0, got {self.period_s!r}")


@dataclass(frozen=True, slots=True)
class RangeReading:
    """One completed sonar reading: sonar index (0-based), range in mm, simulated time."""

    index: int
    range_mm: float
    t_s: float


class SonarSchedule:
    """Which sonar each array fires, and when: slot k completes at k × period (k = 1, 2, ...)."""

    def __init__(self, sonar_count: int, period_s: float = 0.040) -> None:
        if sonar_count < 0:
            raise ValueError("sonar_count must be >= 0")
        self.sonar_count = sonar_count
        self.period_s = period_s
        self.enabled = True
        self._slot = 0
        self._arrays: list[list[int]] = []
        self._pos: list[int] = []
        self.set_polling(range(sonar_count))

    @property
    def polling(self) -> tuple[int, ...]:
        """The current polling sequence, array by array."""
        return tuple(i for arr in self._arrays for i in arr)

    def set_polling(self, sequence: Sequence[int] | range) -> None:
        """POLLING: the firing order (0-based indices; repeats allowed; omitted sonars don't
        fire; an empty sequence silences all, docs/p2os.md §3). Each array keeps its own order."""
        arrays: dict[int, list[int]] = {}
        for index in sequence:
            if not 0 <= index < self.sonar_count:
                raise ValueError(f"sonar index {index} out of range 0..{self.sonar_count - 1}")
            arrays.setdefault(index // ARRAY_SIZE, []).append(index)
        self._arrays = [arrays[k] for k in sorted(arrays)]
        self._pos = [0] * len(self._arrays)

    @property
    def next_time_s(self) -> float:
        """Completion time of the next slot."""
        return (self._slot + 1) * self.period_s

    def fire(self) -> list[int]:
        """Complete the next slot: the sonars (one per array) that fire in it, in array order."""
        self._slot += 1
        if not self.enabled:
            return []
        fired = []
        for a, arr in enumerate(self._arrays):
            fired.append(arr[self._pos[a] % len(arr)])
            self._pos[a] += 1
        return fired


class SonarModel:
    """Casts sonar cones against a fixed set of shapes, with seeded noise."""

    def __init__(
        self,
        shapes: ShapeSet,
        config: SonarConfig,
        rng: np.random.Generator | Sequence[np.random.Generator],
    ) -> None:
        self.shapes = shapes
        self.config = config
        # One noise stream per sonar array: the front ring's readings are then the same for a
        # seed whether or not a rear ring is fitted (its firings draw from their own stream).
        self._rngs = [rng] if isinstance(rng, np.random.Generator) else list(rng)
        if not self._rngs:
            raise ValueError("SonarModel needs at least one random generator")
        half = math.radians(config.cone_deg) / 2.0
        self._offsets = np.zeros(1) if config.rays == 1 else np.linspace(-half, half, config.rays)
        # Compare cosines, not angles; a hair of slack so 90 deg means "never lost".
        self._min_cos = math.cos(math.radians(config.max_incidence_deg)) - 1e-12

    def measure(
        self,
        x_mm: Sequence[float],
        y_mm: Sequence[float],
        th_rad: Sequence[float],
        streams: Sequence[int] | None = None,
    ) -> npt.NDArray[np.float64]:
        """Ranges (mm) for sonars at the given world poses (N,): nearest echo in each cone.

        ``streams[i]`` picks the noise stream (the array) of reading i; default all stream 0.
        """
        cfg = self.config
        n = len(x_mm)
        if n == 0:
            return np.zeros(0)
        r = len(self._offsets)
        # Plain ufuncs below, not np.clip / ndarray.min: at a few dozen values per call their
        # Python-level wrappers cost more than the arithmetic (benchmarks/bench_sim.py).
        ox = np.repeat(np.array(x_mm, dtype=float), r)
        oy = np.repeat(np.array(y_mm, dtype=float), r)
        th = np.add.outer(np.array(th_rad, dtype=float), self._offsets).ravel()
        rng, cos_inc, _ = self.shapes.cast_cos(ox, oy, th)
        # A ray echoes only if its first surface faces it closely enough (specular loss).
        rng[cos_inc < self._min_cos] = np.inf
        ranges = np.minimum.reduce(rng.reshape(n, r), axis=1)
        # Noise is drawn for every reading, echo or not, so the stream depends only on the seed
        # and the number of firings.
        out = ranges + self._noise(n, streams) if cfg.noise_mm > 0.0 else ranges
        result: npt.NDArray[np.float64] = np.minimum(
            np.maximum(out, cfg.min_range_mm), cfg.max_range_mm
        )
        result[ranges > cfg.max_range_mm] = cfg.max_range_mm
        return result

    def _noise(self, n: int, streams: Sequence[int] | None) -> npt.NDArray[np.float64]:
        sigma = self.config.noise_mm
        if streams is None or len(self._rngs) == 1:
            return self._rngs[0].normal(0.0, sigma, n)
        which = np.asarray(streams)
        if which.shape != (n,) or which.min() < 0 or which.max() >= len(self._rngs):
            raise ValueError(f"streams must be {n} indices in 0..{len(self._rngs) - 1}")
        noise = np.empty(n)
        for k, rng in enumerate(self._rngs):
            mask = which == k
            count = int(mask.sum())
            if count:
                noise[mask] = rng.normal(0.0, sigma, count)
        return noise
