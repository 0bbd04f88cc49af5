"""When the face detector runs, what it says about the tracked head, and learning the skin from it.

The adaptive skin mode (:data:`tracking.skin.SKIN_MODES`) finds the person by their face:

- **search**: while no head is tracked, the whole frame is searched every ``search_every`` frames
  (every third search a fine one, for small faces), and after a loss the skin
  blobs of the learned colour that have the lost face's size every frame; a face found must be
  found again in the next frames before tracking starts;
- **confirm**: while a head is tracked, every ``confirm_every`` frames the detector looks around the
  head box for a face of about the tracked size. A face found confirms the head (and re-anchors it
  when it lies off the head point by more than ``recenter`` face widths: the head box has slid onto a
  skin-coloured neighbour); each confirmation also updates the skin model slowly. After
  ``confirm_misses`` misses in a row the whole frame is searched; after twice as many the head is
  dropped (nobody is there any more, or it was never a face);
- **learn**: the skin model is the face's colour (:func:`tracking.skin_model.face_skin_samples`)
  against the colours of the rest of the frame outside the person (the background histogram).

It also says what is wrong with a face a user should know about (:class:`FaceStatus`): too small,
too dark, or partly out of the frame.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from tracking.box import Box
from tracking.face_detector import FaceConfig, FaceDetection, FaceDetector, face_centre
from tracking.observation import FaceStatus
from tracking.skin_model import (
    LearnedSkin,
    SkinModelConfig,
    background_histogram,
    face_skin_samples,
    skin_stats,
)

__all__ = ["Confirmation", "FaceWatch"]

CONFIRM_SIZE = (0.5, 1.8)
"""A confirming face is between these multiples of the tracked face width [-]. The lower end sets the
scan scale: a face 2.2 windows wide is found again in 25 of the 27 HaGRID photos whose face was
found, against 23 at 0.6 (whose scale puts the face close to the window) [-]."""

CONFIRM_REACH = 0.35
"""The confirmation searches the head box grown by this many face widths on every side [-]."""

PROBATION_FRAMES = 3
"""A candidate face must be found again within this many frames to start tracking [-]."""

MAX_PROPOSALS = 3
"""At most this many skin blobs are searched for the lost face per frame [-]."""

FINE_EVERY = 3
"""Every this many whole-frame searches (the first included) is a fine one, down to
``min_face_frac``; the others are coarse, down to ``coarse_face_frac`` (a fine search costs about 4
times as much). Both are frontal only: the profile cascade runs on confirmations after a miss [-]."""

BORDER_CUT = 0.15
"""A face with more than this fraction of its box outside the frame is partly out of view [-]."""


@dataclass(frozen=True)
class Confirmation:
    """The result of one confirmation.

    Attributes:
        face: the face found around the head, or None.
        drop: True when the head has gone unconfirmed for too long and should be dropped.
        elsewhere: a face found by a whole-frame search after repeated misses, or None.
    """

    face: FaceDetection | None
    drop: bool = False
    elsewhere: FaceDetection | None = None


class FaceWatch:
    """The detector's schedule and the skin learning of one tracker.

    Args:
        config: detector settings and schedule.
        skin_config: how the skin model is learned.
    """

    def __init__(self, config: FaceConfig, skin_config: SkinModelConfig) -> None:
        self.config = config
        self.skin_config = skin_config
        self.detector = FaceDetector(config)
        self.reset()

    def reset(self, *, forget_face: bool = True) -> None:
        """No face tracked; the next search runs at once.

        ``forget_face=False`` keeps the last face width (the person was lost, not replaced).
        """
        if forget_face or not hasattr(self, "face_width_px"):
            self.face_width_px = 0.0
        self._since_search = self.config.search_every
        self._searches = 0
        self._candidate: FaceDetection | None = None
        self._candidate_age = 0
        self._since_confirm = 0
        self._misses = 0
        self.last: FaceDetection | None = None
        self.status = FaceStatus.NO_FACE

    # ----------------------------------------------------------------------------- detector
    def search(
        self, frame_bgr: npt.NDArray[np.uint8], proposals: list[Box] | None = None
    ) -> FaceDetection | None:
        """A new face, once the detector has seen it twice (else None).

        A face found by a whole-frame search (every ``search_every`` frames) or near a proposal
        (skin blobs of the learned colour with the last face's size, every frame) is only a
        candidate: it is returned when the next frames' detector finds it again around the same
        place within ``PROBATION_FRAMES``. A real face is found on most frames; the detector's false
        faces (a fist's knuckles, a pattern) come and go, and one of them never starts tracking.

        Args:
            frame_bgr: the frame.
            proposals: boxes where the last face may be now [px], or None.
        """
        if self._candidate is not None:
            pending = self._candidate
            found = self._around(
                frame_bgr,
                pending.box,
                float(pending.box.width),
                scan_min_px=pending.scan_min_px,
                profile=pending.profile,
            )
            if found is not None:
                self._candidate = None
                self.last = found
                return found
            self._candidate_age += 1
            if self._candidate_age >= PROBATION_FRAMES:
                self._candidate = None
            return None
        candidate: FaceDetection | None = self._scheduled(frame_bgr)
        if candidate is None and proposals:
            for box in proposals[:MAX_PROPOSALS]:
                candidate = self._around(frame_bgr, box, self.face_width_px)
                if candidate is not None:
                    break
        if candidate is not None:
            self._candidate, self._candidate_age = candidate, 0
            self.last = candidate
        return None

    def _scheduled(self, frame_bgr: npt.NDArray[np.uint8]) -> FaceDetection | None:
        """The best face of the whole frame when a search is due, else None."""
        self._since_search += 1
        if self._since_search < self.config.search_every:
            return None
        self._since_search = 0
        fine = self._searches % FINE_EVERY == 0
        self._searches += 1
        short = min(frame_bgr.shape[:2])
        frac = self.config.min_face_frac if fine else self.config.coarse_face_frac
        faces = self.detector.detect(frame_bgr, min_face_px=frac * short, profile=False)
        return faces[0] if faces else None

    def _around(
        self,
        frame_bgr: npt.NDArray[np.uint8],
        box: Box,
        width: float,
        *,
        scan_min_px: float = 0.0,
        profile: bool = False,
    ) -> FaceDetection | None:
        """A face of about ``width`` in ``box`` grown by ``CONFIRM_REACH`` widths (cheap).

        ``scan_min_px`` > 0 scans at the scale of an earlier search (a candidate found again).
        """
        if width <= 0:
            return None
        faces = self.detector.detect(
            frame_bgr,
            roi=box.expanded(CONFIRM_REACH * width),
            min_face_px=scan_min_px if scan_min_px > 0 else CONFIRM_SIZE[0] * width,
            max_face_px=CONFIRM_SIZE[1] * width,
            profile=profile,
        )
        return min(faces, key=lambda f: math.dist(f.box.center, box.center)) if faces else None

    def found(self, face: FaceDetection, frame_bgr: npt.NDArray[np.uint8]) -> None:
        """A face starts (or re-anchors) the head: remember its size and rate it."""
        self.face_width_px = float(face.box.width)
        self._since_confirm = 0
        self._misses = 0
        self.last = face
        self.status = self.rate(face.box, frame_bgr)

    def confirm(
        self, frame_bgr: npt.NDArray[np.uint8], head_point: tuple[float, float], head_box: Box
    ) -> Confirmation | None:
        """Look for the tracked face around the head when a confirmation is due, else None."""
        self._since_confirm += 1
        if self._since_confirm < self.config.confirm_every:
            return None
        self._since_confirm = 0
        width = max(self.face_width_px, 1.0)
        roi = head_box.union(Box.from_center(*head_point, width, width)).expanded(CONFIRM_REACH * width)
        faces = self.detector.detect(
            frame_bgr,
            roi=roi,
            min_face_px=CONFIRM_SIZE[0] * width,
            max_face_px=CONFIRM_SIZE[1] * width,
            profile=self._misses > 0,
        )
        if faces:
            face = min(faces, key=lambda f: math.dist(f.box.center, head_point))
            self._misses = 0
            self.face_width_px = 0.7 * self.face_width_px + 0.3 * face.box.width
            self.last = face
            self.status = self.rate(face.box, frame_bgr)
            return Confirmation(face)
        self._misses += 1
        elsewhere = None
        if self._misses >= self.config.confirm_misses:
            found = self.detector.detect(frame_bgr, profile=True)
            elsewhere = found[0] if found else None
        return Confirmation(None, drop=self._misses >= 2 * self.config.confirm_misses, elsewhere=elsewhere)

    def off_centre(self, face: FaceDetection, head_point: tuple[float, float]) -> bool:
        """True when a confirmed face lies so far from the head point that the head must move there."""
        return math.dist(face_centre(face), head_point) > self.config.recenter * max(face.box.width, 1)

    def rate(self, box: Box, frame_bgr: npt.NDArray[np.uint8]) -> FaceStatus:
        """What a user should know about a face: OK, too small, too dark or partly out of view."""
        height, width = frame_bgr.shape[:2]
        inside = box.clipped(width, height)
        if box.area > 0 and inside.area < (1.0 - BORDER_CUT) * box.area:
            return FaceStatus.AT_BORDER
        if box.width < self.config.min_face_px:
            return FaceStatus.TOO_SMALL
        if not inside.is_empty:
            fx0, fy0 = inside.x0 + inside.width // 4, inside.y0 + inside.height // 4
            patch = frame_bgr[fy0 : fy0 + inside.height // 2, fx0 : fx0 + inside.width // 2]
            if (
                patch.size
                and float(np.median(patch.reshape(-1, 3) @ [0.114, 0.587, 0.299])) < self.config.min_face_luma
            ):
                return FaceStatus.TOO_DARK
        return FaceStatus.OK

    # ----------------------------------------------------------------------------- skin
    def learn(
        self,
        frame_bgr: npt.NDArray[np.uint8],
        face_box: Box,
        small_bgr: npt.NDArray[np.uint8],
        factor: int,
        person: list[Box],
        current: LearnedSkin | None,
        *,
        open_px: int,
        close_px: int,
    ) -> LearnedSkin | None:
        """The skin model learned from a face (a new one, or ``current`` moved towards it).

        Args:
            frame_bgr: (H, W, 3) uint8 frame.
            face_box: the detector's face box [px].
            small_bgr: the sub-sampled frame, for the background's colours.
            factor: its sub-sampling factor [px per cell].
            person: boxes of the person's skin (head, hands) left out of the background [px].
            current: the model so far, or None.
            open_px: opening kernel of the model's masks [small px].
            close_px: closing kernel [small px].

        Returns:
            The model, or None when the face gave too few skin pixels (and there was no model).
        """
        samples = face_skin_samples(frame_bgr, face_box, self.skin_config)
        background = _background(small_bgr, factor, [face_box, *person])
        if len(samples) < self.skin_config.min_samples:
            return current if current is None else current.updated(background=background)
        stats = skin_stats(samples)
        if current is None:
            return LearnedSkin(
                stats, self.skin_config, background=background, open_px=open_px, close_px=close_px
            )
        return current.updated(stats, background)


def _background(small_bgr: npt.NDArray[np.uint8], factor: int, person: list[Box]) -> npt.NDArray[np.float64]:
    """The background's chromaticity histogram: the sub-sampled frame outside the person's boxes."""
    h, w = small_bgr.shape[:2]
    keep = np.ones((h, w), bool)
    for box in person:
        grown = box.expanded(0.25 * box.width, 0.25 * box.height)
        x0, y0 = max(grown.x0 // factor, 0), max(grown.y0 // factor, 0)
        x1, y1 = min(-(-grown.x1 // factor), w), min(-(-grown.y1 // factor), h)
        keep[y0:y1, x0:x1] = False
    return background_histogram(small_bgr[keep])
