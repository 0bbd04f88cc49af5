"""What the tracker reports per frame: small frozen records with explicit states.

Right and left are always the PERSON's: with a frontal camera the person's right hand appears on
the image's left side. Unknown positions are NaN (and the state says why); nothing is ``None``.
"""

from __future__ import annotations

import enum
import math
from dataclasses import dataclass

from tracking.box import EMPTY_BOX, Box
from tracking.exceptions import SideError

__all__ = [
    "FaceStatus",
    "HandObservation",
    "HeadObservation",
    "Observation",
    "TargetState",
    "TrackerStatus",
]

NAN_POINT = (math.nan, math.nan)


class TargetState(str, enum.Enum):
    """How a target's position in this frame was obtained."""

    TRACKED = "tracked"
    """Measured from its own skin region (for two hands touching side by side in one blob: its side
    of the blob, split between the hands)."""
    OCCLUDED = "occluded"
    """Touching the face, or overlapping the other hand; measured from the visible part or held."""
    PREDICTED = "predicted"
    """Not seen in this frame; extrapolated from its previous motion (briefly)."""
    LOST = "lost"
    """Not known; position NaN."""


class TrackerStatus(str, enum.Enum):
    """The tracker's overall state."""

    SEARCHING = "searching"
    """No person: waiting for the automatic initialisation."""
    TRACKING = "tracking"
    """A person's head is followed (hands may be in any state)."""


class FaceStatus(str, enum.Enum):
    """What a user should know about the face the tracker sees (or does not see)."""

    OK = "ok"
    """A face was found and is large, bright and inside the frame enough to track."""
    NO_FACE = "no_face"
    """No face found (the tracker is searching)."""
    TOO_SMALL = "too_small"
    """A face is tracked but narrower than ``face.min_face_px``: move closer or film at a higher
    resolution."""
    TOO_DARK = "too_dark"
    """A face is tracked but its skin is darker than ``face.min_face_luma``: add light."""
    AT_BORDER = "at_border"
    """The face is partly out of the frame: centre the person in the view."""
    UNCHECKED = "unchecked"
    """A head is tracked by colour alone (fixed skin mode, or auto before a face was detected)."""


@dataclass(frozen=True)
class HandObservation:
    """One hand in one frame.

    Attributes:
        point_px: hand position (x, y) [px]: the centre of gravity of the hand's own skin pixels
            (its hand part when the blob is a bare forearm or arm); NaN when LOST.
        box: box around the hand part [px]; ``EMPTY_BOX`` when LOST.
        confidence: 0 (unknown) .. 1 (clearly seen) [-].
        state: how the point was obtained.
    """

    point_px: tuple[float, float] = NAN_POINT
    box: Box = EMPTY_BOX
    confidence: float = 0.0
    state: TargetState = TargetState.LOST

    @property
    def is_known(self) -> bool:
        """True when ``point_px`` holds a position (any state but LOST)."""
        return self.state is not TargetState.LOST


@dataclass(frozen=True)
class HeadObservation:
    """The head in one frame.

    Attributes:
        box: head bounding box [px]; ``EMPTY_BOX`` when LOST.
        face_center_px: the face's centre (x, y) [px]: the centre of the face detector's box,
            carried from frame to frame by the face skin's motion (adaptive skin modes), or the mean
            of the face's skin pixels (fixed mode, or before the detector saw the face); NaN when
            LOST.
        state: how the box was obtained.
        skin_center_px: mean of the face's skin pixels (x, y) [px], the head point of the paper's
            mode; the avatar mapping calibrates with it (its counterpart on the avatar is the mean
            of the face skin a camera sees). NaN when LOST.
    """

    box: Box = EMPTY_BOX
    face_center_px: tuple[float, float] = NAN_POINT
    state: TargetState = TargetState.LOST
    skin_center_px: tuple[float, float] = NAN_POINT

    @property
    def skin_centre(self) -> tuple[float, float]:
        """The mean of the face's skin pixels [px] (``face_center_px`` where none was recorded)."""
        x, _ = self.skin_center_px
        return self.skin_center_px if math.isfinite(x) else self.face_center_px


LOST_HAND = HandObservation()
LOST_HEAD = HeadObservation()


@dataclass(frozen=True)
class Observation:
    """Everything the tracker found in one frame.

    Attributes:
        frame_index: 0-based index of the frame in the stream [-].
        timestamp_s: time of the frame [s].
        status: the tracker's state after this frame.
        head: the head box and face centre.
        right_hand: the person's right hand (image left in a frontal view).
        left_hand: the person's left hand.
        turn_deg: accumulated head turn [deg], > 0 = the person turns to their own left
            (MPEG-4 head_yaw sign).
        nick_deg: accumulated head nick [deg], > 0 = head down (MPEG-4 head_pitch sign).
        turn_rate_deg: change of turn in this frame [deg/frame].
        nick_rate_deg: change of nick in this frame [deg/frame].
        num_features: facial features tracked in this frame [-].
        frame_size: (width, height) of the frame [px].
        face_status: what is known of the face: found and fine, not found, too small, too dark,
            partly out of view, or not checked (colour-only tracking).
    """

    frame_index: int
    timestamp_s: float
    status: TrackerStatus = TrackerStatus.SEARCHING
    head: HeadObservation = LOST_HEAD
    right_hand: HandObservation = LOST_HAND
    left_hand: HandObservation = LOST_HAND
    turn_deg: float = 0.0
    nick_deg: float = 0.0
    turn_rate_deg: float = 0.0
    nick_rate_deg: float = 0.0
    num_features: int = 0
    frame_size: tuple[int, int] = (0, 0)
    face_status: FaceStatus = FaceStatus.NO_FACE

    @property
    def found(self) -> bool:
        """True when a person is being tracked in this frame."""
        return self.status is TrackerStatus.TRACKING

    def hand(self, side: str) -> HandObservation:
        """The person's ``"right"`` or ``"left"`` hand."""
        if side == "right":
            return self.right_hand
        if side == "left":
            return self.left_hand
        raise SideError(f"unknown hand side {side!r}; valid: ['right', 'left']")
