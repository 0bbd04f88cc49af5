"""Statistics of a run in bounded memory: timings, fractions and counts over any number of frames.

A live run can last for hours, so nothing here keeps one entry per frame. :class:`Reservoir` keeps
the exact count, mean and maximum, and for percentiles the samples themselves up to its capacity
(exact percentiles for shorter runs); past it, a uniform random sample of that size (Vitter's
algorithm R with a seeded generator). The percentiles of a uniform sample of k = 4096 values
estimate the run's: the rank of the sample's p90 is within +-0.47 % of the true rank (one
standard error, sqrt(p (1 - p) / k)) whatever the run's length.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
import numpy.typing as npt

#: Samples a :class:`Reservoir` keeps by default.
RESERVOIR_CAPACITY = 4096


class Reservoir:
    """Count, mean, maximum and percentiles of a stream of values, in bounded memory.

    Args:
        capacity: samples kept for the percentiles (exact up to this many values).
        seed: seed of the replacement draws past ``capacity`` (runs are reproducible).
    """

    def __init__(self, capacity: int = RESERVOIR_CAPACITY, *, seed: int = 0) -> None:
        if capacity < 1:
            raise ValueError(f"a reservoir holds at least 1 sample, got capacity {capacity}")
        self.capacity = int(capacity)
        self._samples = np.empty(self.capacity, np.float64)
        self._rng = np.random.default_rng(seed)
        self.count = 0
        self._sum = 0.0
        self.max = -math.inf

    def add(self, value: float) -> None:
        """Record one value."""
        value = float(value)
        if self.count < self.capacity:
            self._samples[self.count] = value
        else:
            slot = int(self._rng.integers(0, self.count + 1))
            if slot < self.capacity:
                self._samples[slot] = value
        self.count += 1
        self._sum += value
        self.max = max(self.max, value)

    @property
    def exact(self) -> bool:
        """Whether every value is kept (the percentiles are exact)."""
        return self.count <= self.capacity

    @property
    def mean(self) -> float:
        """Mean of every value (NaN when empty)."""
        return self._sum / self.count if self.count else math.nan

    def samples(self) -> npt.NDArray[np.float64]:
        """The values kept (a copy): all of them, or a uniform sample of ``capacity``."""
        return self._samples[: min(self.count, self.capacity)].copy()

    def percentile(self, q: float) -> float:
        """The ``q``-th percentile (0-100) of the values kept (NaN when empty)."""
        if not self.count:
            return math.nan
        return float(np.percentile(self._samples[: min(self.count, self.capacity)], q))


@dataclass
class Counter:
    """How many of the frames so far had a property: a fraction in O(1) memory."""

    hits: int = 0
    total: int = 0

    def add(self, hit: bool) -> None:
        """Record one frame."""
        self.hits += bool(hit)
        self.total += 1

    @property
    def fraction(self) -> float:
        """The share of frames with the property, hits / total (NaN before the first frame)."""
        return self.hits / self.total if self.total else math.nan


@dataclass
class Tally:
    """Counts of the values a per-frame label took (a handful of distinct labels)."""

    counts: dict[str, int] = field(default_factory=dict)

    def add(self, label: str) -> None:
        """Record one frame's label."""
        self.counts[label] = self.counts.get(label, 0) + 1
