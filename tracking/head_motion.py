"""Head turn and nick from facial feature motion relative to the face (paper, equations 1 and 2).

A pure translation moves the facial features and the mean of all face pixels alike; a rotation moves
the features (eyes, nose, mouth, on the front of the head) more than the face's outline. With the
median of the tracked features ``(m_i, n_i)`` and the mean of all face skin pixels ``(p_i, q_i)`` in
frame ``i`` [px]:

    du = (m_i - m_{i-1}) - (p_i - p_{i-1}),    dv = (n_i - n_{i-1}) - (q_i - q_{i-1})      (1)
    dphi_u = sin(gamma * du * pi / 180),       dphi_v = sin(gamma * dv * pi / 180)          (2)

Both medians are taken over the same features (those that survived from ``i-1`` to ``i``). ``gamma``
[deg/px] converts relative motion to degrees; ``gamma * du`` is the rotation in degrees and the sine
is read in radians, i.e. the rate reported is ``degrees(sin(radians(gamma * du)))`` [deg/frame],
which equals ``gamma * du`` for small motions and saturates softly for large ones.

``gamma`` by default follows the face size: ``gamma = gamma_deg_per_face_width / face_width_px``,
since a feature on the front of a head of radius ``r ~ 0.55 face widths`` moves ``r * dtheta`` for a
rotation ``dtheta``, i.e. about ``57.3 / 0.55 ~ 100`` degrees per face width of relative motion. Set
``gamma_deg_per_px`` for the paper's fixed factor instead.

As the absolute angle cannot be observed, each frame the accumulated angle is multiplied by
``pullback < 1`` before the new change is added, so the head returns to the central viewing direction.

Sign convention (MPEG-4 ``head_yaw`` / ``head_pitch``, frontal camera, image x right, y down):
``turn > 0`` when the person turns to their own left (the face moves towards image right), and
``nick > 0`` when the head tilts down (the face moves towards image bottom).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from tracking.exceptions import ConfigError
from tracking.features import FeatureStep, column_median

__all__ = ["HeadMotion", "HeadMotionConfig", "HeadMotionEstimator"]


@dataclass(frozen=True)
class HeadMotionConfig:
    """Settings of the turn/nick estimate.

    Attributes:
        gamma_deg_per_face_width: rotation per face width of relative feature motion [deg].
        gamma_deg_per_px: the paper's fixed scale factor [deg/px]; overrides the above when set.
        pullback: factor < 1 applied to the accumulated angles each frame (drift pull-back) [-].
        min_features: fewer tracked features give no change in that frame [-].
        max_step_deg: a per-frame change larger than this is an outlier and ignored [deg].
    """

    gamma_deg_per_face_width: float = 100.0
    gamma_deg_per_px: float | None = None
    pullback: float = 0.97
    min_features: int = 5
    max_step_deg: float = 15.0

    def __post_init__(self) -> None:
        if not self.gamma_deg_per_face_width > 0:
            raise ConfigError(
                f"head_motion.gamma_deg_per_face_width must be > 0 [deg], got {self.gamma_deg_per_face_width}"
            )
        if self.gamma_deg_per_px is not None and not self.gamma_deg_per_px > 0:
            raise ConfigError(
                f"head_motion.gamma_deg_per_px must be > 0 [deg/px] or unset, got {self.gamma_deg_per_px}"
            )
        if not 0.0 <= self.pullback < 1.0:
            raise ConfigError(
                f"head_motion.pullback must be in [0, 1) (a factor below 1 against drift), got "
                f"{self.pullback}"
            )
        if self.min_features < 1 or not self.max_step_deg > 0:
            raise ConfigError(
                "head_motion: need min_features >= 1 and max_step_deg > 0, got "
                f"{self.min_features} and {self.max_step_deg}"
            )


@dataclass(frozen=True)
class HeadMotion:
    """Head rotation estimate of one frame.

    Attributes:
        turn_deg: accumulated turn (yaw) [deg], > 0 = the person turns to their own left.
        nick_deg: accumulated nick (pitch) [deg], > 0 = head down.
        turn_rate_deg: change of turn in this frame [deg/frame].
        nick_rate_deg: change of nick in this frame [deg/frame].
        du_px: relative horizontal feature motion, equation 1 [px].
        dv_px: relative vertical feature motion, equation 1 [px].
        valid: False when this frame gave no change (too few features, occlusion, outlier).
    """

    turn_deg: float
    nick_deg: float
    turn_rate_deg: float
    nick_rate_deg: float
    du_px: float
    dv_px: float
    valid: bool


class HeadMotionEstimator:
    """Integrates equations 1 and 2 over frames, with the drift pull-back.

    Args:
        config: scale factor, pull-back and gates.
    """

    def __init__(self, config: HeadMotionConfig | None = None) -> None:
        self.config = config or HeadMotionConfig()
        self.reset()

    def reset(self) -> None:
        """Back to the central viewing direction."""
        self._turn = 0.0
        self._nick = 0.0

    def gamma(self, face_width_px: float) -> float:
        """The scale factor for a face of this width [deg/px]."""
        if self.config.gamma_deg_per_px is not None:
            return self.config.gamma_deg_per_px
        return self.config.gamma_deg_per_face_width / max(face_width_px, 1.0)

    def hold(self) -> HeadMotion:
        """A frame without a measurement: only the pull-back acts."""
        return self._step(0.0, 0.0, 0.0, 0.0, valid=False)

    def update(
        self,
        step: FeatureStep,
        face_mean_previous_px: tuple[float, float],
        face_mean_current_px: tuple[float, float],
        face_width_px: float,
    ) -> HeadMotion:
        """Apply equations 1 and 2 to one frame.

        Args:
            step: feature positions before and now (same features).
            face_mean_previous_px: mean of all face pixels in the previous frame (p, q) [px].
            face_mean_current_px: mean of all face pixels in this frame [px].
            face_width_px: width of the head box, scales ``gamma`` [px].

        Returns:
            The :class:`HeadMotion` of this frame.
        """
        means = (*face_mean_previous_px, *face_mean_current_px)
        if step.tracked < self.config.min_features or not all(map(math.isfinite, means)):
            return self.hold()
        med = column_median(np.hstack((step.previous_px, step.current_px)))
        du = float(med[2] - med[0]) - (face_mean_current_px[0] - face_mean_previous_px[0])
        dv = float(med[3] - med[1]) - (face_mean_current_px[1] - face_mean_previous_px[1])
        gamma = self.gamma(face_width_px)
        turn_rate = math.degrees(math.sin(math.radians(gamma * du)))
        nick_rate = math.degrees(math.sin(math.radians(gamma * dv)))
        if max(abs(turn_rate), abs(nick_rate)) > self.config.max_step_deg:
            return self._step(0.0, 0.0, du, dv, valid=False)
        return self._step(turn_rate, nick_rate, du, dv, valid=True)

    def _step(self, turn_rate: float, nick_rate: float, du: float, dv: float, *, valid: bool):
        self._turn = self.config.pullback * self._turn + turn_rate
        self._nick = self.config.pullback * self._nick + nick_rate
        return HeadMotion(self._turn, self._nick, turn_rate, nick_rate, du, dv, valid)
