"""How the simulated avatar compares with its kinematic reference, frame by frame.

:class:`PhysicsMetrics` collects what :class:`retarget.physics.PhysicsStage` measures each frame
(hand positions, joint errors, penetration, force saturation, timings) and sums it up for the
``physics`` block of ``summary.json``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
import numpy.typing as npt

#: Penetration beyond which a frame counts as interpenetrating in the report [m].
PENETRATION_TOLERANCE_M = 0.005


@dataclass
class PhysicsMetrics:
    """Per-frame comparison of the simulated avatar with its kinematic reference.

    Attributes:
        fps: frame rate [Hz] (for the jerk).
        sides: the hands measured.
    """

    fps: float
    sides: tuple[str, ...]
    hands_sim: list[npt.NDArray[np.float64]] = field(default_factory=list)
    hands_ref: list[npt.NDArray[np.float64]] = field(default_factory=list)
    driven: list[npt.NDArray[np.bool_]] = field(default_factory=list)
    joint_sq: float = 0.0
    joint_n: int = 0
    limit_overshoot: float = 0.0
    penetration: list[float] = field(default_factory=list)
    reference_penetration: list[float] = field(default_factory=list)
    saturated: int = 0
    saturated_frames: int = 0
    actuator_substeps: int = 0
    sim_ms: list[float] = field(default_factory=list)
    metrics_ms: list[float] = field(default_factory=list)

    def add(
        self,
        *,
        hands_sim: npt.NDArray[np.float64],
        hands_ref: npt.NDArray[np.float64],
        driven: npt.NDArray[np.bool_],
        joint_error: npt.NDArray[np.float64],
        limit_overshoot: float,
        joint_driven: npt.NDArray[np.bool_],
        penetration_m: float,
        reference_penetration_m: float,
        saturated: int,
        actuator_substeps: int,
        sim_ms: float,
    ) -> None:
        """Record one frame (hands: (n_sides, 3) world positions [m]; joint error [rad])."""
        self.hands_sim.append(hands_sim)
        self.hands_ref.append(hands_ref)
        self.driven.append(driven)
        self.joint_sq += float(np.sum(joint_error[joint_driven] ** 2))
        self.limit_overshoot = max(self.limit_overshoot, limit_overshoot)
        self.joint_n += int(np.count_nonzero(joint_driven))
        self.penetration.append(penetration_m)
        self.reference_penetration.append(reference_penetration_m)
        self.saturated += saturated
        self.saturated_frames += saturated > 0
        self.actuator_substeps += actuator_substeps
        self.sim_ms.append(sim_ms)

    def summary(self) -> dict:
        """Medians, percentiles and maxima over the frames so far.

        - ``ms_per_frame``: the simulation (controller, inverse dynamics, substeps);
          ``metrics_ms_per_frame``: these measurements;
        - ``hand_error_cm``: distance of each simulated hand from the reference's, over the frames
          where that arm is driven (``all_frames``: every frame, released arms included);
        - ``joint_tracking_rms_deg``: actuated joints of driven arms, spine, neck and head;
          ``joint_limit_overshoot_deg``: how far beyond its limit any actuated joint went (MuJoCo's
          limits are soft);
        - ``penetration_mm``: the deepest contact of any substep (arms against body or desk), and the
          reference's own interpenetration with the same geoms, frame by frame;
        - ``force_saturation``: the fraction of actuator-substeps at the force limit, the frames with
          any, and the largest |force| / limit (MuJoCo clamps: at most 1);
        - ``hand_jerk_m_s3``: the third finite difference of each hand's position at the frame rate,
          median and RMS, simulated and reference, over runs of driven frames.
        """
        n = len(self.hands_sim)
        if n == 0:
            return {"frames": 0}
        sim, ref = np.array(self.hands_sim), np.array(self.hands_ref)  # (n, sides, 3)
        driven = np.array(self.driven)  # (n, sides)
        error = np.linalg.norm(sim - ref, axis=2) * 100.0
        pen = np.array(self.penetration) * 1e3
        ref_pen = np.array(self.reference_penetration) * 1e3
        jerk_sim, jerk_ref = _jerk(sim, driven, self.fps), _jerk(ref, driven, self.fps)
        tolerance_mm = PENETRATION_TOLERANCE_M * 1e3
        return {
            "frames": n,
            "ms_per_frame": _stats(self.sim_ms, (50, 90), ("median", "p90")),
            "metrics_ms_per_frame": _stats(self.metrics_ms, (50, 90), ("median", "p90")),
            "hand_error_cm": {
                **_stats(error[driven], (50, 95), ("median", "p95")),
                "hand_frames": int(np.count_nonzero(driven)),
                "all_frames": _stats(error.ravel(), (50, 95), ("median", "p95")),
            },
            "joint_tracking_rms_deg": math.degrees(math.sqrt(self.joint_sq / max(self.joint_n, 1))),
            "joint_limit_overshoot_deg": math.degrees(max(self.limit_overshoot, 0.0)),
            "penetration_mm": {
                "max": float(pen.max()),
                "frames_over_tolerance": int(np.count_nonzero(pen > tolerance_mm)),
                "tolerance": tolerance_mm,
                "reference_max": float(ref_pen.max()),
                "reference_frames_interpenetrating": int(np.count_nonzero(ref_pen > 0.0)),
                "reference_frames_over_tolerance": int(np.count_nonzero(ref_pen > tolerance_mm)),
                "reference_frames_deeper_than_simulation": int(np.count_nonzero(ref_pen > pen)),
            },
            "force_saturation": {
                "fraction": self.saturated / max(self.actuator_substeps, 1),
                "frames": self.saturated_frames,
            },
            "hand_jerk_m_s3": {
                "simulated": jerk_sim,
                "reference": jerk_ref,
            },
        }


def _stats(values: npt.ArrayLike, percentiles: tuple[int, ...], names: tuple[str, ...]) -> dict[str, float]:
    v = np.asarray(values, dtype=np.float64).ravel()
    if v.size == 0:
        return dict.fromkeys(names, float("nan"))
    return {name: float(np.percentile(v, p)) for name, p in zip(names, percentiles, strict=True)}


def _jerk(positions: npt.NDArray[np.float64], driven: npt.NDArray[np.bool_], fps: float) -> dict[str, float]:
    """Median and RMS of |third difference| * fps^3 over windows of 4 driven frames [m/s^3]."""
    if len(positions) < 4:
        return {"median": float("nan"), "rms": float("nan"), "windows": 0}
    third = positions[3:] - 3 * positions[2:-1] + 3 * positions[1:-2] - positions[:-3]
    magnitude = np.linalg.norm(third, axis=2) * fps**3  # (n - 3, sides)
    ok = driven[3:] & driven[2:-1] & driven[1:-2] & driven[:-3]
    values = magnitude[ok]
    if values.size == 0:
        return {"median": float("nan"), "rms": float("nan"), "windows": 0}
    return {
        "median": float(np.median(values)),
        "rms": float(np.sqrt(np.mean(values**2))),
        "windows": int(values.size),
    }
