"""Idle behaviour when tracking is off or lost: slight random head motion and eye blinking.

Blinks (after the eye-blink literature: spontaneous rate ~10-20 per minute, duration ~100-400 ms,
a fast close and a slower opening): inter-blink intervals are drawn from a gamma distribution with
mean ``blink_interval_s`` (shape 3: regular but not periodic, never closer than ``min_interval_s``);
each blink lasts ``blink_duration_s`` (150 ms), closing in the first 40 % and opening in the rest,
the upper eyelids fully closed (1024 IRISD, FAP 19/20) at 40 % of the blink.

Head motion: each axis (turn, nick, roll) is a sum of three sinusoids with random phases and
frequencies between 0.05 and 0.35 Hz, amplitudes of a few degrees. Everything is deterministic for
a given seed.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
import numpy.typing as npt

from retarget.exceptions import ConfigError

FULLY_CLOSED_IRISD = 1024.0


@dataclass(frozen=True)
class IdleSettings:
    """Idle behaviour parameters.

    Attributes:
        blink_interval_s: mean time between blinks [s].
        min_interval_s: shortest time between blinks [s].
        blink_duration_s: one blink [s].
        head_amplitude_deg: (turn, nick, roll) peak amplitude of the head motion [deg].
        seed: random seed.
    """

    blink_interval_s: float = 4.0
    min_interval_s: float = 1.2
    blink_duration_s: float = 0.15
    head_amplitude_deg: tuple[float, float, float] = (3.0, 2.0, 1.0)
    seed: int = 0

    def __post_init__(self) -> None:
        if not (0 < self.blink_duration_s < self.min_interval_s <= self.blink_interval_s):
            raise ConfigError(
                "idle: need 0 < blink_duration_s < min_interval_s <= blink_interval_s; got "
                f"{self.blink_duration_s}, {self.min_interval_s}, {self.blink_interval_s}"
            )


@dataclass
class IdleBehaviour:
    """Blinks and head micro-motion as functions of time (stateless queries, any order).

    Args:
        settings: parameters and seed.
        horizon_s: blinks are scheduled up to this time, extended on demand [s].
    """

    settings: IdleSettings = field(default_factory=IdleSettings)
    horizon_s: float = 600.0

    def __post_init__(self) -> None:
        self._rng = np.random.default_rng(self.settings.seed)
        self._blink_starts: list[float] = []
        self._scheduled_to = 0.0
        self._schedule(self.horizon_s)
        rng = np.random.default_rng(self.settings.seed + 1)
        self._freqs = rng.uniform(0.05, 0.35, (3, 3))
        self._phases = rng.uniform(0.0, 2 * math.pi, (3, 3))
        self._weights = rng.uniform(0.5, 1.0, (3, 3))
        self._weights /= self._weights.sum(axis=1, keepdims=True)

    def _schedule(self, until_s: float) -> None:
        s = self.settings
        t = self._scheduled_to
        shape = 3.0
        while t < until_s:
            gap = max(s.min_interval_s, float(self._rng.gamma(shape, s.blink_interval_s / shape)))
            t += gap
            self._blink_starts.append(t)
        self._scheduled_to = t
        self._starts = np.array(self._blink_starts)

    def blink_starts(self, until_s: float) -> npt.NDArray[np.float64]:
        """Start times of the blinks before ``until_s`` [s]."""
        if until_s > self._scheduled_to:
            self._schedule(until_s)
        return self._starts[self._starts < until_s].copy()

    def eyelid_closure(self, t_s: float) -> float:
        """Upper-eyelid closure at ``t_s`` [IRISD]: 0 open, 1024 fully closed."""
        if t_s > self._scheduled_to:
            self._schedule(t_s + 60.0)
        d = self.settings.blink_duration_s
        starts = self._starts
        k = int(np.searchsorted(starts, t_s, side="right")) - 1
        if k < 0:
            return 0.0
        u = (t_s - starts[k]) / d
        if not 0.0 <= u <= 1.0:
            return 0.0
        close = 0.4
        shape = u / close if u <= close else (1.0 - u) / (1.0 - close)
        return FULLY_CLOSED_IRISD * (0.5 - 0.5 * math.cos(math.pi * shape))

    def head_deg(self, t_s: float) -> tuple[float, float, float]:
        """(turn, nick, roll) of the idle head at ``t_s`` [deg]."""
        values = (self._weights * np.sin(2 * math.pi * self._freqs * t_s + self._phases)).sum(axis=1)
        amp = np.asarray(self.settings.head_amplitude_deg)
        turn, nick, roll = (values * amp).tolist()
        return turn, nick, roll
