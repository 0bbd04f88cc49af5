"""Per-target motion state (head, right hand, left hand) and the estimated shoulders.

Velocities are per frame [px/frame]: the paper's method is frame to frame, and a live camera's
timestamps jitter. A box is predicted by moving it with the target's velocity; an unseen target's
velocity decays by ``predicted_velocity_decay`` each frame, except while two hands are merged into
one blob, where it is held so that crossing hands keep their identity.

The hand point of a skin region (also of a whole bare arm) is :func:`tracking.hand_point.hand_point`;
its hand length and shoulder estimate are set here, in head widths.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import numpy as np

from tracking.box import EMPTY_BOX, Box
from tracking.exceptions import ConfigError
from tracking.observation import NAN_POINT, TargetState

__all__ = ["MotionConfig", "Track", "shoulder_point"]


@dataclass(frozen=True)
class MotionConfig:
    """Prediction, loss and hand-point settings (lengths in head widths).

    Attributes:
        velocity_smoothing: weight of the newest velocity measurement, in (0, 1] [-].
        predicted_velocity_decay: velocity factor per unseen frame, in [0, 1] [-].
        max_predicted_frames: frames a hand is PREDICTED before it is LOST [-].
        max_occluded_frames: frames a hand may stay OCCLUDED on the face or the other hand [-].
        head_max_predicted_frames: frames the head is PREDICTED before tracking restarts [-].
        search_margin: the search box is the predicted box grown by this fraction of its size [-].
        hand_length: length of a hand (wrist to fingertips) [head widths]: a hand is about as long
            as the face is high, about 1.4 face widths.
        shoulder_dx: shoulder offset sideways from the face centre [head widths].
        shoulder_dy: shoulder offset down from the face centre [head widths].
        head_max_aspect: the head box is cut (from the top) to at most this height/width [-].
        head_size_smoothing: weight of the newest head box size, in (0, 1] [-].
        head_size_jump: a head region whose width differs from the tracked head's by more than this
            fraction has an arm or hand merged into it; the head box then keeps its size and moves
            with the facial features [-].
        min_visible_fraction: a hand on the face is measured when at least this fraction of its
            usual area lies outside the head box [-].
        min_head_area_fraction: the head is missed when its region shrinks below this fraction of
            its usual area [-].
        min_hand_area_fraction: the usual area of a hand is taken as at least this fraction of the
            head's, so that a small fragment cannot keep a hand on the face [-].
    """

    velocity_smoothing: float = 0.6
    predicted_velocity_decay: float = 0.8
    max_predicted_frames: int = 8
    max_occluded_frames: int = 50
    head_max_predicted_frames: int = 5
    search_margin: float = 0.3
    hand_length: float = 1.45
    shoulder_dx: float = 1.0
    shoulder_dy: float = 1.0
    head_max_aspect: float = 1.5
    head_size_smoothing: float = 0.3
    head_size_jump: float = 0.25
    min_visible_fraction: float = 0.15
    min_head_area_fraction: float = 0.2
    min_hand_area_fraction: float = 0.1

    def __post_init__(self) -> None:
        for field in dataclasses.fields(self):
            if not getattr(self, field.name) >= 0:
                raise ConfigError(f"motion.{field.name} must be >= 0, got {getattr(self, field.name)}")
        for name in ("velocity_smoothing", "head_size_smoothing"):
            if not 0 < getattr(self, name) <= 1:
                raise ConfigError(f"motion.{name} must be in (0, 1], got {getattr(self, name)}")
        if self.predicted_velocity_decay > 1:
            raise ConfigError(
                f"motion.predicted_velocity_decay must be in [0, 1], got {self.predicted_velocity_decay}"
            )
        if self.hand_length <= 0 or self.head_max_aspect <= 0:
            raise ConfigError(
                "motion.hand_length and motion.head_max_aspect must be > 0, got "
                f"{self.hand_length} and {self.head_max_aspect}"
            )


class Track:
    """Mutable state of one target between frames (internal to the tracker).

    Attributes:
        point: position (x, y) [px]: hand point, or face centre for the head.
        velocity: (vx, vy) [px/frame].
        box: the target's box [px] (hand part, or head box).
        region_box: box of the whole skin region (a whole arm for bare arms) [px].
        state: the state reported for this frame.
        missed: consecutive frames without a measurement of its own [-].
        confidence: 0..1 [-].
        ref_area_px: usual area of the target's skin region [px^2].
    """

    def __init__(self) -> None:
        self.point = np.array(NAN_POINT, np.float64)
        self.velocity = np.zeros(2, np.float64)
        self.box: Box = EMPTY_BOX
        self.region_box: Box = EMPTY_BOX
        self.state = TargetState.LOST
        self.missed = 0
        self.confidence = 0.0
        self.ref_area_px = 0.0

    @property
    def active(self) -> bool:
        """True unless LOST."""
        return self.state is not TargetState.LOST

    def lose(self) -> None:
        """Forget the target."""
        self.__init__()  # type: ignore[misc]

    def start(self, point: tuple[float, float], box: Box, region_box: Box, area_px: float) -> None:
        """Begin tracking at a measured position, at rest."""
        self.point = np.array(point, np.float64)
        self.velocity = np.zeros(2, np.float64)
        self.box, self.region_box = box, region_box
        self.state, self.missed, self.confidence = TargetState.TRACKED, 0, 1.0
        self.ref_area_px = float(area_px)

    def predicted_point(self) -> tuple[float, float]:
        """Where the target is expected in the next frame [px]."""
        (px, py), (vx, vy) = self.point.tolist(), self.velocity.tolist()
        return (px + vx, py + vy)

    def search_box(self, margin: float, min_margin_px: float) -> Box:
        """The region box moved by the velocity and grown by ``margin`` of its size [px]."""
        vx, vy = self.velocity.tolist()
        moved = self.region_box.shifted(vx, vy)
        dx = max(margin * moved.width, min_margin_px) + abs(vx)
        dy = max(margin * moved.height, min_margin_px) + abs(vy)
        return moved.expanded(dx, dy)

    def measure(
        self,
        point: tuple[float, float],
        box: Box,
        region_box: Box,
        *,
        state: TargetState,
        confidence: float,
        alpha: float | None,
    ) -> None:
        """Take a measured position; ``alpha=None`` keeps the velocity unchanged."""
        new = np.array(point, np.float64)
        if alpha is not None and all(map(math.isfinite, self.point.tolist())):
            self.velocity = alpha * (new - self.point) + (1.0 - alpha) * self.velocity
        self.point = new
        self.box, self.region_box = box, region_box
        self.state, self.confidence = state, float(confidence)

    def coast(self, decay: float, *, state: TargetState, confidence: float) -> None:
        """Advance one unseen frame by the (decaying) velocity."""
        self.velocity = self.velocity * decay
        vx, vy = self.velocity.tolist()
        self.point = self.point + self.velocity
        self.box = self.box.shifted(vx, vy)
        self.region_box = self.region_box.shifted(vx, vy)
        self.state, self.confidence = state, float(confidence)


def shoulder_point(
    face_center: tuple[float, float], head_width: float, side: str, config: MotionConfig
) -> tuple[float, float]:
    """Estimated shoulder (x, y) [px] of the person's ``"right"`` (image left) or ``"left"`` side."""
    sign = -1.0 if side == "right" else 1.0
    return (
        face_center[0] + sign * config.shoulder_dx * head_width,
        face_center[1] + config.shoulder_dy * head_width,
    )
