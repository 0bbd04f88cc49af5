"""Head turn and nick from facial feature motion relative to the face (paper, equations 1 and 2).

Turn (the paper's method). A pure translation moves the facial features and the mean of all face
pixels alike; a rotation about the vertical axis moves the features (eyes, nose, mouth, on the front
of the head) across a face outline that stays put (the outline is the head's own silhouette). With
the median of the tracked features ``(m_i, n_i)`` and the mean of all face skin pixels ``(p_i, q_i)``
in frame ``i`` [px]:

    du = (m_i - m_{i-1}) - (p_i - p_{i-1}),    dv = (n_i - n_{i-1}) - (q_i - q_{i-1})      (1)
    dphi_u = sin(gamma * du * pi / 180),       dphi_v = sin(gamma * dv * pi / 180)          (2)

Both medians are taken over the same features (those that survived from ``i-1`` to ``i``). ``gamma``
[deg/px] converts relative motion to degrees: ``gamma * du`` is the rotation in degrees and the sine
is read in radians, i.e. the rate reported is ``degrees(sin(radians(gamma * du)))`` [deg/frame],
which equals ``gamma * du`` for small motions and saturates softly for large ones. ``gamma`` follows
the face size: ``gamma = gamma_deg_per_face_width / face_width_px`` (set ``gamma_deg_per_px`` for
the paper's fixed factor instead). The default, 130 degrees per face width, was calibrated on the
synthetic operator (``retarget.synthetic``, head turns of +-25 degrees): a feature on the front of a
head of radius ~0.55 face widths moves ``0.55 * dtheta`` face widths, ~100 deg per face width, and
the face pixels' mean follows the features by about a quarter, since the visible face is not a flat
disc but the front of a head.

Nick. Equation 1 fails for a nod: the face's skin is bounded above and below by the hairline and
the chin, which rotate with the head, so the mean of the face pixels moves down with a nod almost as
much as the features (measured on the synthetic operator: 0.52 vs 0.55 px per degree; equation 1
then anticorrelates with the nick). What a nod changes and a translation does not is the face's
vertical extent: seen from the paper's camera, 30 degrees above the eyes, a head tilting down by
``dtheta`` turns its face away, and the feature constellation's vertical scale ``s`` changes by
``ds / s = -tan(30 deg) * dtheta``. Hence the default ``nick_cue="foreshortening"``:

    dphi_v = sin(nick_foreshortening_deg * (1 - s) * pi / 180),

with ``s`` the Theil-Sen (median of pairwise slopes) vertical scale between the features' positions
in frames ``i-1`` and ``i``, robust to features on a static overlay, a blink or the mouth, and
``nick_foreshortening_deg = 1 / tan(30 deg) rad = 99 deg``. An isotropic scale change (coming closer)
reads as a nod up and is pulled back. ``nick_cue="relative_motion"`` is the paper's equation 1 for
the nick, with the same ``gamma``.

Which cue suits which camera (:meth:`HeadMotionConfig.for_camera`). Measured with
``scripts/eval_head_pose.py`` against MediaPipe face-mesh head pose on the three frontal shared
clips (correlation with the reference pitch passed through the same pull-back; at the clips' own
640x360 / scaled to 1280x720 / stretched to 640x480):

- head_nodding: foreshortening 0.82 / 0.88 / -0.06, equation 1 0.78 / 0.80 / 0.84;
- WolfgangLanger_Pexels (a hand over the face): 0.44 / -0.53 / -0.16 against 0.73 / 0.73 / 0.68;
- head_stationary (head almost still): -0.09 / 0.10 / -0.25 against 0.50 / 0.68 / 0.60.

So a camera tilted less than ``FORESHORTENING_MIN_TILT_DEG`` gets equation 1; no shared clip is
filmed from above, where the foreshortening cue was designed and tested (the synthetic operator:
0.96, equation 1 -0.97; its frontal camera 0.26 and -0.77, but its smooth skin model is not a face).
The foreshortening cue's collapse on stretched frames comes from the head box, cut at
``MotionConfig.head_max_aspect`` = 1.5 widths: a face stretched 4/3 loses its chin, and the features
there. With 2.0, head_nodding's foreshortening nick gives 0.95 at 640x360 and 0.84 stretched; that
default is not changed yet, as it moves every tracked output the project's figures quote.

As the absolute angle cannot be observed, each frame the accumulated angle is multiplied by a factor
below 1 (``pullback`` 0.97 for the turn, ``nick_pullback`` 0.94 for the nick: time constants of
about 33 and 17 frames) before the new change is added, so the head returns to the central viewing
direction. Both factors were chosen on the synthetic operator together with the real clips: a
factor nearer 1 follows slow turns better but lets noise (speech, a smile) accumulate.

Sign convention (MPEG-4 ``head_yaw`` / ``head_pitch``, frontal camera, image x right, y down):
``turn > 0`` when the person turns to their own left (the face moves towards image right), and
``nick > 0`` when the head tilts down (the face moves towards image bottom, and is foreshortened).
"""

from __future__ import annotations

import dataclasses
import functools
import math
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from tracking.exceptions import ConfigError
from tracking.features import FeatureStep, column_median

__all__ = [
    "FORESHORTENING_MIN_TILT_DEG",
    "NICK_CUES",
    "PAPER_TILT_DEG",
    "HeadMotion",
    "HeadMotionConfig",
    "HeadMotionEstimator",
    "vertical_scale",
]

NICK_CUES = ("foreshortening", "relative_motion")
"""Valid values of :attr:`HeadMotionConfig.nick_cue`."""

PAPER_TILT_DEG = 30.0
"""The paper's camera looks this far down [deg]; the default ``nick_foreshortening_deg`` is for it."""

FORESHORTENING_MIN_TILT_DEG = 15.0
"""A camera tilted down less than this [deg] (a frontal webcam, or one below the eyes) gets equation
1 for the nick from :meth:`HeadMotionConfig.for_camera`: it measured better on the three frontal
shared clips (module docstring)."""


@dataclass(frozen=True)
class HeadMotionConfig:
    """Settings of the turn/nick estimate.

    Attributes:
        gamma_deg_per_face_width: rotation per face width of relative feature motion [deg].
        gamma_deg_per_px: the paper's fixed scale factor [deg/px]; overrides the above when set.
        pullback: factor < 1 applied to the accumulated turn each frame (drift pull-back) [-].
        nick_pullback: the same for the nick; None = ``pullback``. The default is stronger than
            the turn's, as the foreshortening cue is noisier (expressions, a blink) [-].
        nick_cue: ``"foreshortening"`` (vertical scale of the features, the default) or
            ``"relative_motion"`` (the paper's equation 1, as for the turn).
        nick_foreshortening_deg: nick per relative vertical compression of the features [deg]:
            ``1 / tan(camera pitch)`` in radians, 99 deg for a camera looking 30 deg down.
        min_pair_separation: feature pairs closer than this vertically do not vote for the scale
            [face heights].
        min_features: fewer tracked features give no change in that frame [-].
        max_step_deg: a per-frame change larger than this is an outlier and ignored [deg].
    """

    gamma_deg_per_face_width: float = 130.0
    gamma_deg_per_px: float | None = None
    pullback: float = 0.97
    nick_pullback: float | None = 0.94
    nick_cue: str = "foreshortening"
    nick_foreshortening_deg: float = 100.0
    min_pair_separation: float = 0.1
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
        if self.nick_pullback is not None and not 0.0 <= self.nick_pullback < 1.0:
            raise ConfigError(
                f"head_motion.nick_pullback must be in [0, 1) or unset, got {self.nick_pullback}"
            )
        if self.nick_cue not in NICK_CUES:
            raise ConfigError(f"head_motion.nick_cue must be one of {list(NICK_CUES)}, got {self.nick_cue!r}")
        if not self.nick_foreshortening_deg > 0 or not 0 <= self.min_pair_separation < 1:
            raise ConfigError(
                "head_motion: need nick_foreshortening_deg > 0 [deg] and 0 <= min_pair_separation < 1 "
                f"[face heights], got {self.nick_foreshortening_deg} and {self.min_pair_separation}"
            )
        if self.min_features < 1 or not self.max_step_deg > 0:
            raise ConfigError(
                "head_motion: need min_features >= 1 and max_step_deg > 0, got "
                f"{self.min_features} and {self.max_step_deg}"
            )

    @property
    def nick_pullback_factor(self) -> float:
        """The pull-back factor applied to the nick: ``nick_pullback``, or ``pullback`` when unset."""
        return self.pullback if self.nick_pullback is None else self.nick_pullback

    def for_camera(self, tilt_down_deg: float) -> HeadMotionConfig:
        """This config with the nick cue for a camera looking ``tilt_down_deg`` down at the face.

        From ``FORESHORTENING_MIN_TILT_DEG`` up, the cue is the foreshortening, its gain scaled by
        ``tan(30 deg) / tan(tilt)`` (the default gain is for the paper's 30 degrees, so that camera
        gets this config unchanged). Below it, the cue is equation 1 (``"relative_motion"``). The
        cue is picked from the tilt whatever ``nick_cue`` this config had.

        Args:
            tilt_down_deg: the camera's downward tilt [deg]; negative when it looks up.

        Returns:
            A new :class:`HeadMotionConfig` (equal to this one for the paper's camera).
        """
        if not math.isfinite(tilt_down_deg):
            raise ConfigError(f"camera tilt must be a finite angle [deg], got {tilt_down_deg}")
        if tilt_down_deg < FORESHORTENING_MIN_TILT_DEG:
            return dataclasses.replace(self, nick_cue="relative_motion")
        ratio = math.tan(math.radians(PAPER_TILT_DEG)) / math.tan(math.radians(tilt_down_deg))
        return dataclasses.replace(
            self, nick_cue="foreshortening", nick_foreshortening_deg=self.nick_foreshortening_deg * ratio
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
        vertical_scale: vertical scale of the features from the previous frame to this one [-]
            (1 = unchanged; NaN when not measured, and with the ``relative_motion`` cue).
    """

    turn_deg: float
    nick_deg: float
    turn_rate_deg: float
    nick_rate_deg: float
    du_px: float
    dv_px: float
    valid: bool
    vertical_scale: float = math.nan


def vertical_scale(
    previous_px: npt.NDArray[np.float64], current_px: npt.NDArray[np.float64], min_separation_px: float
) -> float:
    """Theil-Sen vertical scale of a feature set between two frames (NaN when undetermined).

    Args:
        previous_px: (n, 2) feature positions (x, y) in the previous frame [px].
        current_px: (n, 2) the same features in this frame [px].
        min_separation_px: pairs closer than this vertically (in the previous frame) are skipped [px].

    Returns:
        The median over feature pairs of (y_i - y_j) now / (y_i - y_j) before [-]; NaN with fewer
        than 8 usable pairs.
    """
    n = len(previous_px)
    if n < 4:
        return math.nan
    i, j = _pairs(n)
    before = previous_px[i, 1] - previous_px[j, 1]
    usable = np.abs(before) >= max(min_separation_px, 1e-6)
    if np.count_nonzero(usable) < 8:
        return math.nan
    now = current_px[i[usable], 1] - current_px[j[usable], 1]
    return float(column_median((now / before[usable])[:, None])[0])


@functools.lru_cache(maxsize=64)
def _pairs(n: int) -> tuple[npt.NDArray[np.intp], npt.NDArray[np.intp]]:
    """Index pairs i < j of n items (cached: the feature count takes few values)."""
    i, j = np.triu_indices(n, 1)
    return i, j


class HeadMotionEstimator:
    """Integrates the turn and nick changes over frames, with the drift pull-back.

    Args:
        config: scale factors, nick cue, pull-back and gates.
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
        face_height_px: float | None = None,
    ) -> HeadMotion:
        """Apply equations 1 and 2 (and the nick cue) to one frame.

        Args:
            step: feature positions before and now (same features).
            face_mean_previous_px: mean of all face pixels in the previous frame (p, q) [px].
            face_mean_current_px: mean of all face pixels in this frame [px].
            face_width_px: width of the head box, scales ``gamma`` [px].
            face_height_px: height of the head box, scales the pair separation [px]; default
                the width.

        Returns:
            The :class:`HeadMotion` of this frame.
        """
        c = self.config
        means = (*face_mean_previous_px, *face_mean_current_px)
        if step.tracked < c.min_features or not all(map(math.isfinite, means)):
            return self.hold()
        med = column_median(np.hstack((step.previous_px, step.current_px)))
        du = float(med[2] - med[0]) - (face_mean_current_px[0] - face_mean_previous_px[0])
        dv = float(med[3] - med[1]) - (face_mean_current_px[1] - face_mean_previous_px[1])
        gamma = self.gamma(face_width_px)
        turn_rate = math.degrees(math.sin(math.radians(gamma * du)))
        scale = math.nan  # measured only for the foreshortening cue, which needs it
        if c.nick_cue == "relative_motion":
            nick_rate = math.degrees(math.sin(math.radians(gamma * dv)))
        else:
            height = face_width_px if face_height_px is None else face_height_px
            scale = vertical_scale(step.previous_px, step.current_px, c.min_pair_separation * height)
            nick_rate = (
                math.degrees(math.sin(math.radians(c.nick_foreshortening_deg * (1.0 - scale))))
                if math.isfinite(scale)
                else 0.0
            )
        if max(abs(turn_rate), abs(nick_rate)) > c.max_step_deg:
            return self._step(0.0, 0.0, du, dv, valid=False, scale=scale)
        return self._step(turn_rate, nick_rate, du, dv, valid=True, scale=scale)

    def _step(
        self,
        turn_rate: float,
        nick_rate: float,
        du: float,
        dv: float,
        *,
        valid: bool,
        scale: float = math.nan,
    ) -> HeadMotion:
        c = self.config
        self._turn = c.pullback * self._turn + turn_rate
        self._nick = c.nick_pullback_factor * self._nick + nick_rate
        return HeadMotion(self._turn, self._nick, turn_rate, nick_rate, du, dv, valid, scale)
