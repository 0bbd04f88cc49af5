"""Smoothing and outlier rejection for tracked points and angles.

- :class:`OneEuroFilter`: Casiez, Roussel and Vogel, "1 Euro Filter: A Simple Speed-based Low-pass
  Filter for Noisy Input in Interactive Systems" (CHI 2012). A first-order low-pass whose cutoff
  rises with the signal's speed: little jitter at rest, little lag in fast motion.
- :class:`OutlierGate`: rejects samples that would need a speed no hand can reach, bridges short
  gaps by extrapolating the last velocity, and reports when a gap is too long to bridge.

Both work on vectors (a 2D point, a 3D target, a pair of angles) and on irregular timestamps.
"""

from __future__ import annotations

import enum
import math
from dataclasses import dataclass, field

import numpy as np
import numpy.typing as npt

from retarget.exceptions import ConfigError


def _alpha(cutoff_hz: float, dt_s: float) -> float:
    tau = 1.0 / (2.0 * math.pi * cutoff_hz)
    return 1.0 / (1.0 + tau / dt_s)


@dataclass
class OneEuroFilter:
    """The 1 Euro filter over a vector signal.

    The defaults suit pixel coordinates at 25-30 fps: on a 2 px jitter they keep 29 % of it at
    rest and lag a 400 px/s sweep by 0.6 frames (tests/test_filters.py).

    Attributes:
        min_cutoff_hz: cutoff at rest [Hz]; lower = less jitter, more lag when slow.
        beta: speed coefficient [1/unit]: cutoff = min_cutoff_hz + beta * |speed [unit/s]|.
        d_cutoff_hz: cutoff of the speed estimate [Hz].
    """

    min_cutoff_hz: float = 0.5
    beta: float = 0.01
    d_cutoff_hz: float = 1.0
    _x: npt.NDArray[np.float64] | None = field(default=None, init=False, repr=False)
    _dx: npt.NDArray[np.float64] | None = field(default=None, init=False, repr=False)
    _t: float | None = field(default=None, init=False, repr=False)

    def __post_init__(self) -> None:
        if not (self.min_cutoff_hz > 0 and self.d_cutoff_hz > 0 and self.beta >= 0):
            raise ConfigError(
                "One Euro filter needs min_cutoff_hz > 0, d_cutoff_hz > 0, beta >= 0; got "
                f"{self.min_cutoff_hz}, {self.d_cutoff_hz}, {self.beta}"
            )

    def reset(self) -> None:
        """Forget the past: the next sample passes through unfiltered."""
        self._x = self._dx = None
        self._t = None

    def __call__(self, value: npt.ArrayLike, t_s: float) -> npt.NDArray[np.float64]:
        """Filter one sample taken at time ``t_s`` [s]; returns the filtered value (a copy)."""
        x = np.asarray(value, dtype=np.float64)
        if self._x is None or self._t is None:
            self._x, self._dx, self._t = x.copy(), np.zeros_like(x), t_s
            return x.copy()
        dt = t_s - self._t
        if dt <= 0:  # repeated or out-of-order timestamp: hold
            return self._x.copy()
        assert self._dx is not None
        dx = (x - self._x) / dt
        a_d = _alpha(self.d_cutoff_hz, dt)
        self._dx = a_d * dx + (1.0 - a_d) * self._dx
        cutoff = self.min_cutoff_hz + self.beta * float(np.linalg.norm(self._dx))
        a = _alpha(cutoff, dt)
        self._x = a * x + (1.0 - a) * self._x
        self._t = t_s
        return self._x.copy()


class GateDecision(enum.Enum):
    """What the gate did with a sample."""

    ACCEPTED = "accepted"
    REJECTED = "rejected"  # implausible jump: the prediction was returned instead
    BRIDGED = "bridged"  # no sample: extrapolated from the last velocity
    LOST = "lost"  # no sample for longer than the bridge: no value


@dataclass
class OutlierGate:
    """Rejects physically impossible jumps and bridges short gaps.

    Attributes:
        max_speed: the fastest plausible motion [unit/s] (hands: about 5 m/s, or in pixels the
            equivalent at the tracking distance).
        max_bridge_s: gaps up to this long are bridged by extrapolation [s].
        max_rejections: after this many rejections in a row, the new position is accepted (the
            target really moved; e.g. tracking re-found the hand elsewhere).
    """

    max_speed: float
    max_bridge_s: float = 0.3
    max_rejections: int = 3
    _x: npt.NDArray[np.float64] | None = field(default=None, init=False, repr=False)
    _v: npt.NDArray[np.float64] | None = field(default=None, init=False, repr=False)
    _t: float | None = field(default=None, init=False, repr=False)
    _t_seen: float | None = field(default=None, init=False, repr=False)
    _rejections: int = field(default=0, init=False, repr=False)

    def __post_init__(self) -> None:
        if not (self.max_speed > 0 and self.max_bridge_s >= 0 and self.max_rejections >= 0):
            raise ConfigError(
                f"outlier gate needs max_speed > 0, max_bridge_s >= 0, max_rejections >= 0; "
                f"got {self.max_speed}, {self.max_bridge_s}, {self.max_rejections}"
            )

    def reset(self) -> None:
        """Forget the past."""
        self._x = self._v = None
        self._t = self._t_seen = None
        self._rejections = 0

    def __call__(
        self, value: npt.ArrayLike | None, t_s: float
    ) -> tuple[npt.NDArray[np.float64] | None, GateDecision]:
        """Gate one sample (``None``: nothing observed this frame) taken at ``t_s`` [s]."""
        if value is None:
            return self._bridge(t_s)
        x = np.asarray(value, dtype=np.float64)
        if self._x is None or self._t is None or self._t_seen is None:
            self._accept(x, t_s, velocity=np.zeros_like(x))
            return x.copy(), GateDecision.ACCEPTED
        dt = max(t_s - self._t, 1e-6)
        speed = float(np.linalg.norm(x - self._x)) / dt
        if speed > self.max_speed and self._rejections < self.max_rejections:
            self._rejections += 1
            predicted, decision = self._bridge(t_s)
            return predicted, GateDecision.REJECTED if predicted is not None else decision
        velocity = (x - self._x) / dt if self._rejections == 0 else np.zeros_like(x)
        self._accept(x, t_s, velocity=velocity)
        return x.copy(), GateDecision.ACCEPTED

    def _accept(self, x: npt.NDArray[np.float64], t_s: float, *, velocity: npt.NDArray[np.float64]) -> None:
        self._x, self._v, self._t, self._t_seen = x.copy(), velocity, t_s, t_s
        self._rejections = 0

    def _bridge(self, t_s: float) -> tuple[npt.NDArray[np.float64] | None, GateDecision]:
        if self._x is None or self._t_seen is None or self._v is None:
            return None, GateDecision.LOST
        gap = t_s - self._t_seen
        if gap > self.max_bridge_s:
            return None, GateDecision.LOST
        # Extrapolate with a velocity that fades to zero over the bridge (no runaway).
        fade = max(0.0, 1.0 - gap / max(self.max_bridge_s, 1e-9))
        predicted = self._x + self._v * gap * fade
        return predicted, GateDecision.BRIDGED
