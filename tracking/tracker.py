"""The tracker: skin blobs to head box, hand points and head turn/nick, frame by frame.

Two ways to find the person (``skin.mode``, :data:`tracking.skin.SKIN_MODES`):

- ``fixed`` (the paper, section 3): the fixed U,V cloud, and tracking starts on three skin blobs
  (head above two hands) or on one confirmed face-like blob;
- ``adaptive`` and ``auto`` (default): a face detector finds the face (:mod:`tracking.face_watch`),
  this person's skin colour is learned from it (:mod:`tracking.skin_model`), the head's region is
  kept to the face's neighbourhood, the detector confirms the head now and then (re-anchoring it
  when it slid off the face), and a new hand must be plausible: its size fits the face, it lies
  within arm's reach of the shoulders the face implies, it joins an arm or it moves against the
  running background (:mod:`tracking.scene_motion`), and it is not the face. With no face in view
  for ``AUTO_FALLBACK_S``, ``auto`` also lets the paper's colour initialisation start (the head is
  then reported UNCHECKED until the detector sees it).

Per frame (paper, sections 3 to 5):

1. Skin segmentation and blob recognition on the sub-sampled image (:mod:`tracking.blobs`).
2. Not tracking yet: initialisation (the detector, or :mod:`tracking.initialisation`).
3. Tracking: the head box is predicted from its motion, its blob is the one most present in it,
   and its skin region is grown at full resolution inside the grown box. The hands are matched to
   blobs jointly (:mod:`tracking.association`) and grown inside their blob's box; a bare arm's hand
   point is its hand part (:func:`tracking.hand_point.hand_point`).
4. Hand touching the face: only the skin outside the head box (and the neck) counts for the hand
   (:mod:`tracking.hands`). The head box keeps its size and is moved by the median feature motion
   while a hand is in contact, or while its region is far wider or narrower than the tracked head
   (an arm merged with the face), and the head rotation is held.
5. Two hands in one blob: split between the hands when they touch side by side; coasting at
   constant velocity when they overlap (identities follow the motion).
6. Facial features give turn (equations 1 and 2) and nick (the features' foreshortening, or
   equation 1; :mod:`tracking.head_motion`).
7. Loss: an unseen hand is PREDICTED for a few frames, then LOST, and re-acquired from any new hand
   candidate; a lost head restarts the search (after ``head_max_predicted_frames``).
"""

from __future__ import annotations

import logging
import math
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from tracking.association import MatchKind, match_hands
from tracking.blobs import Blob, BlobMap, Region, grow_region, recognise_blobs, subsample, subsample_factor
from tracking.box import Box
from tracking.config import TrackerConfig
from tracking.exceptions import FrameError
from tracking.face_detector import FaceDetection, face_centre
from tracking.face_watch import FaceWatch
from tracking.features import FaceFeatureTracker, FeatureStep, column_median
from tracking.frames import check_frame, is_too_small
from tracking.hands import SIDES, HandTracks
from tracking.head_motion import HeadMotion, HeadMotionEstimator
from tracking.initialisation import FaceConfirmer, find_person
from tracking.observation import FaceStatus, HeadObservation, Observation, TargetState, TrackerStatus
from tracking.scene_motion import SceneMotion
from tracking.skin import SkinClassifier
from tracking.skin_model import LearnedSkin
from tracking.targets import Track, shoulder_point

__all__ = ["FrameDebug", "Tracker"]

logger = logging.getLogger(__name__)

_REST = HeadMotion(0.0, 0.0, 0.0, 0.0, 0.0, 0.0, False)

AUTO_FALLBACK_S = 2.0
"""In ``auto`` skin mode, the paper's colour initialisation may start after this long without a
detected face [s]."""

HEAD_ROI = (0.25, 0.6, 0.25, 0.5)
"""The head's skin region is grown at most this far around the face box: sideways, above (forehead
and hair), sideways, below (chin and neck) [face widths]."""

ARM_LENGTH = 1.5
"""A blob at least this many hand lengths across joins an arm (a bare forearm or arm) [-]."""

FACE_BLOB_AREA = (0.25, 2.5)
"""After a loss, skin blobs of the learned colour with this many (last face width)^2 of area are where
the detector looks first [-]."""

HAND_REACH = 5.0
"""A new hand lies at most this many head widths from the shoulder the face implies (an arm is about
4.4 head widths long, and a hand nearer the camera looks farther away) [-]."""


@dataclass(frozen=True)
class FrameDebug:
    """What the overlay draws besides the observation (arrays are not to be modified).

    Attributes:
        regions: the full-resolution skin regions grown this frame (head first).
        features_px: (n, 2) facial feature positions (x, y) in this frame [px].
        feature_median_px: median of the features (x, y) [px]; NaN when none.
        blob_map: this frame's blob recognition.
        face: the face the detector found in this frame, if it ran and found one.
    """

    regions: tuple[Region, ...]
    features_px: npt.NDArray[np.float64]
    feature_median_px: tuple[float, float]
    blob_map: BlobMap | None
    face: FaceDetection | None = None


class Tracker:
    """Tracks one person's head and hands in a stream of BGR frames.

    Args:
        config: all settings; by default the face detector and the learned skin (``skin.mode``).

    Example:
        >>> tracker = Tracker()
        >>> obs = tracker.process(frame_bgr, timestamp_s=0.0)  # doctest: +SKIP
        >>> obs.right_hand.point_px, obs.turn_deg  # doctest: +SKIP
    """

    def __init__(self, config: TrackerConfig | None = None) -> None:
        self.config = config or TrackerConfig()
        self._features = FaceFeatureTracker(self.config.features)
        self._head_motion = HeadMotionEstimator(self.config.head_motion)
        self._confirmer = FaceConfirmer(self.config.init)
        self._hands = HandTracks(self.config)
        self._motion = _REST
        self._mode = self.config.skin.mode
        self._watch = FaceWatch(self.config.face, self.config.skin_model) if self._mode != "fixed" else None
        self._scene = SceneMotion(self.config.scene_motion)
        self.reset()

    def reset(self) -> None:
        """Forget everything: the next frame is the first of a new stream."""
        self._frame_index = 0
        self._size: tuple[int, int] | None = None
        self._scene.reset()
        self._unseen_s = 0.0
        self._last_time_s = math.nan
        self._restart()

    @property
    def status(self) -> TrackerStatus:
        """SEARCHING or TRACKING."""
        return TrackerStatus.TRACKING if self._head.active else TrackerStatus.SEARCHING

    @property
    def debug(self) -> FrameDebug:
        """Regions and features of the last frame, for :func:`tracking.overlay.draw_overlay`."""
        return self._debug

    def process(self, frame_bgr: npt.NDArray[np.uint8], timestamp_s: float) -> Observation:
        """Track one frame.

        Args:
            frame_bgr: (H, W, 3) uint8 BGR frame; not modified.
            timestamp_s: time of the frame [s].

        Returns:
            The :class:`Observation` of this frame.

        Raises:
            FrameError: the frame is not a (H, W, 3) uint8 array, is empty or is too large.
        """
        index = self._frame_index
        try:
            frame = check_frame(frame_bgr)
        except FrameError as err:
            raise FrameError(f"frame {index}: {err}") from None
        self._frame_index += 1
        height, width = frame.shape[:2]
        if self._size != (width, height):
            if self._size is not None:
                logger.info("frame size changed from %s to %s: restarting", self._size, (width, height))
            self._size = (width, height)
            self._scene.reset()
            self._restart()
        dt = 0.0 if not math.isfinite(self._last_time_s) else max(0.0, float(timestamp_s) - self._last_time_s)
        self._last_time_s = float(timestamp_s)
        self._debug = FrameDebug((), np.zeros((0, 2)), (math.nan, math.nan), None)
        self._motion = HeadMotion(self._motion.turn_deg, self._motion.nick_deg, 0.0, 0.0, 0.0, 0.0, False)
        if is_too_small(frame):
            self._restart()
            return Observation(index, float(timestamp_s), frame_size=(width, height))
        factor = subsample_factor(width, height, self.config.blobs.small_long_side_px)
        small = subsample(frame, factor)
        self._regions: list[Region] = []
        self._step = FeatureStep(np.zeros((0, 2)), np.zeros((0, 2)))
        self._face: FaceDetection | None = None
        blob_map = self._blobs(frame, factor, small)
        if self._watch is not None:
            self._scene.update(small, factor, self._target_boxes())
            if not self._head.active:
                proposals = self._proposals(blob_map) if self._learned is not None else None
                self._face = self._watch.search(frame, proposals)
                if self._face is not None:
                    self._learn(frame, self._face.box, small, factor)
                    blob_map = self._blobs(frame, factor, small)
        if self._head.active:
            self._track(frame, blob_map)
        elif self._face is not None:
            self._start_on_face(frame, blob_map, self._face)
        elif self._mode == "fixed" or (self._mode == "auto" and self._unseen_s >= AUTO_FALLBACK_S):
            self._initialise(frame, blob_map)
        self._unseen_s = 0.0 if self._head.active else self._unseen_s + dt
        return self._observe(index, float(timestamp_s), blob_map)

    def _blobs(self, frame: npt.NDArray[np.uint8], factor: int, small: npt.NDArray[np.uint8]) -> BlobMap:
        height, width = frame.shape[:2]
        return recognise_blobs(
            frame,
            self._skin,
            factor=factor,
            min_area_px=self.config.blobs.min_area_frac * width * height,
            small=small,
        )

    # ----------------------------------------------------------------------------- set-up
    def _restart(self, *, forget_person: bool = True) -> None:
        """Start searching again.

        ``forget_person=False`` (the head was lost) keeps the learned skin and the face size, so the
        same person is found again by colour and confirmed by the detector.
        """
        self._head = Track()
        self._hands.reset()
        self._features.reset()
        self._head_motion.reset()
        self._confirmer.reset()
        if self._watch is not None:
            self._watch.reset(forget_face=forget_person)
        if forget_person or not hasattr(self, "_learned"):
            self._skin: SkinClassifier = self.config.skin
            self._learned: LearnedSkin | None = None
        self._face_checked = False
        self._face_c = (math.nan, math.nan)
        self._face_mean = (math.nan, math.nan)
        self._head_size = (0.0, 0.0)
        self._motion = _REST
        self._regions = []
        self._step = FeatureStep(np.zeros((0, 2)), np.zeros((0, 2)))
        self._debug = FrameDebug((), np.zeros((0, 2)), (math.nan, math.nan), None)
        self._face = None

    def _proposals(self, blob_map: BlobMap) -> list[Box]:
        """Blobs of the learned skin colour with about the size of the face last seen [px]."""
        assert self._watch is not None
        width = self._watch.face_width_px
        if width <= 0:
            return []
        out = [
            b.box
            for b in blob_map.blobs
            if FACE_BLOB_AREA[0] * width**2 <= b.area_px <= FACE_BLOB_AREA[1] * width**2
            and 0.5 * width <= b.box.width <= 2.5 * width
        ]
        return out[:3]

    def _target_boxes(self) -> list[Box]:
        """The head and hand boxes of the last frame (the person, not background) [px]."""
        boxes = [t.region_box for t in self._hands.tracks.values() if t.active]
        if self._head.active:
            boxes.append(self._head.box)
        return boxes

    def _learn(
        self, frame: npt.NDArray[np.uint8], face_box: Box, small: npt.NDArray[np.uint8], factor: int
    ) -> None:
        """Learn (or update) the skin model from a detected face.

        Without enough face skin to learn from, the fixed cloud stays.
        """
        assert self._watch is not None
        person = [t.region_box for t in self._hands.tracks.values() if t.active]
        cfg = self.config.skin
        learned = self._watch.learn(
            frame, face_box, small, factor, person, self._learned, open_px=cfg.open_px, close_px=cfg.close_px
        )
        self._learned = learned
        self._skin = learned if learned is not None else self.config.skin

    def _start_on_face(self, frame: npt.NDArray[np.uint8], blob_map: BlobMap, face: FaceDetection) -> None:
        """Start head tracking on a detected face, and the hands on plausible blobs."""
        assert self._watch is not None
        if not self._start_head(frame, blob_map, None, min_features=0, face_box=face.box):
            return
        self._watch.found(face, frame)
        self._face_checked = True
        self._face_c = face_centre(face)
        self._regions += self._hands.reacquire(
            frame, blob_map, {self._head_label(blob_map)}, self._head, self._skin, plausible=self._plausible
        )

    def _face_centre(self) -> tuple[float, float]:
        """The reported face centre [px].

        Where the detector put it, carried from frame to frame by the facial features' median
        motion (adaptive modes, once a face was detected); else the mean of the face's skin pixels.
        """
        if self._watch is None or not self._face_checked or not math.isfinite(self._face_c[0]):
            x, y = (float(v) for v in self._head.point)
            return (x, y)
        return self._face_c

    def _face_motion(self) -> tuple[float, float] | None:
        """This frame's face motion from the facial features [px], or None with too few of them."""
        if self._step.tracked < self.config.head_motion.min_features:
            return None
        dx, dy = self._step.median_displacement()
        return (float(dx), float(dy))

    def _head_label(self, blob_map: BlobMap) -> int:
        counts = blob_map.label_counts(self._head.box)
        return int(np.argmax(counts[1:]) + 1) if counts[1:].any() else 0

    def _head_limit(self, center: tuple[float, float] | None = None, width: float | None = None) -> Box:
        """The most the head's region may span: the face box grown by :data:`HEAD_ROI` [px]."""
        assert self._watch is not None
        w = width if width is not None else max(self._watch.face_width_px, 1.0)
        cx, cy = center if center is not None else (float(self._head.point[0]), float(self._head.point[1]))
        left, up, right, down = HEAD_ROI
        return Box(
            int(cx - (0.5 + left) * w),
            int(cy - (0.5 + up) * w),
            int(cx + (0.5 + right) * w),
            int(cy + (0.5 + down) * w),
        )

    def _plausible(self, blob_map: BlobMap, blob: Blob) -> bool:
        """A new hand in the adaptive modes: within reach of a shoulder, and moving or an arm."""
        head = self._head
        width = max(float(head.box.width), 1.0)
        hand_length = self.config.motion.hand_length * width
        reach = HAND_REACH * width
        point = self._face_centre()
        cx, cy = blob.centroid
        if all(
            math.dist((cx, cy), shoulder_point(point, width, side, self.config.motion)) > reach
            for side in SIDES
        ):
            return False
        box = blob.box
        arm = math.hypot(box.width, box.height) >= ARM_LENGTH * hand_length
        border = box.x0 <= 0 or box.x1 >= blob_map.frame_width or box.y1 >= blob_map.frame_height
        return arm or border or self._scene.moves(blob_map, blob)

    def _initialise(self, frame: npt.NDArray[np.uint8], blob_map: BlobMap) -> None:
        area = float(blob_map.frame_width * blob_map.frame_height)
        person = find_person(blob_map.blobs, area, self.config.init)
        if person is not None:
            if self._start_head(frame, blob_map, person.head, min_features=0):
                for side, blob in zip(SIDES, (person.right, person.left), strict=True):
                    if blob is not None:
                        region = self._hands.start(frame, blob_map, side, blob, self._head, self._skin)
                        if region is not None:
                            self._regions.append(region)
                logger.debug("initialised on three blobs")
            return
        face = self._confirmer.update(blob_map.blobs, area)
        if face is not None:
            needed = self.config.init.face_min_features
            if self._start_head(frame, blob_map, face, min_features=needed):
                logger.debug("initialised on a single face blob (hands lost)")
            else:
                self._confirmer.reset()

    def _start_head(
        self,
        frame: npt.NDArray[np.uint8],
        blob_map: BlobMap,
        blob: Blob | None,
        *,
        min_features: int,
        face_box: Box | None = None,
        keep_angles: bool = False,
    ) -> bool:
        """Start the head on a blob (colour initialisation) or on a detected face box.

        ``keep_angles``: the head moves onto the face it already was (a re-anchor): the turn and nick
        go on from their values instead of starting from the central view.
        """
        if face_box is not None:
            limit = self._head_limit(face_box.center, float(face_box.width))
            counts = blob_map.label_counts(face_box)
            labels = [int(k) for k in np.nonzero(counts)[0] if k and counts[k] >= 0.2 * counts[1:].max()]
            region = grow_region(frame, blob_map, labels, limit, self._skin)
            if region.area_px < 0.1 * face_box.area:  # no skin of this colour on the face
                return False
        else:
            assert blob is not None
            region = grow_region(
                frame, blob_map, [blob.label], blob.box.expanded(blob_map.factor), self._skin
            )
        if region.is_empty:
            return False
        box = self._head_box_of(region.box)
        face = region.within(box)
        if face.is_empty:
            return False
        mean, area = face.centroid, face.area_px
        self._features.reset()
        count = self._features.prepare(frame, box, face)
        if count < min_features:
            self._features.reset()
            return False
        self._head.start(mean, box, box, area)
        self._head_size = (float(box.width), float(box.height))
        self._face_mean = mean
        if not keep_angles:
            self._head_motion.reset()
        self._regions.append(region)
        return True

    # ----------------------------------------------------------------------------- tracking
    def _track(self, frame: npt.NDArray[np.uint8], blob_map: BlobMap) -> None:
        cfg = self.config.motion
        head = self._head
        self._step = self._features.track(frame)
        predicted_head = head.box.shifted(*head.velocity)
        head_search = head.search_box(cfg.search_margin, 2 * blob_map.factor)
        previous, motion = head.point.copy(), None
        if self._watch is not None and self._face_checked:
            motion = self._face_motion()
            cx, cy = self._face_c
            if motion is not None:
                self._face_c = (cx + motion[0], cy + motion[1])
            head_search = head_search.intersection(self._head_limit(self._face_c))
        counts = blob_map.label_counts(predicted_head)
        head_label = int(np.argmax(counts[1:]) + 1) if counts[1:].any() else 0
        predictions = self._hands.predictions(2 * blob_map.factor)
        matches = match_hands(blob_map, predictions, head_label, predicted_head, head.box.width)
        hand_labels = {m.blob.label for m in matches.values() if m.blob is not None}
        contact = any(
            m.kind is MatchKind.ON_FACE or predictions[s].box.overlaps(predicted_head)
            for s, m in matches.items()
        )
        if not self._track_head(frame, blob_map, counts, head_label, hand_labels, head_search, contact):
            return
        if self._watch is not None and self._face_checked and motion is None:
            cx, cy = self._face_c  # too few features: the face moves as its skin does
            dx, dy = (head.point - previous).tolist()
            self._face_c = (cx + dx, cy + dy)
        hands, skin = self._hands, self._skin
        self._regions += hands.update(frame, blob_map, matches, head_label, head, skin)
        plausible = self._plausible if self._watch is not None else None
        self._regions += hands.reacquire(
            frame, blob_map, hand_labels | {head_label}, head, skin, plausible=plausible
        )
        if self._watch is not None:
            self._check_face(frame, blob_map, contact)

    def _check_face(self, frame: npt.NDArray[np.uint8], blob_map: BlobMap, contact: bool) -> None:
        """The detector's confirmation now and then: re-anchor, update the skin, or drop the head."""
        assert self._watch is not None
        head = self._head
        centre = self._face_centre()
        result = self._watch.confirm(frame, centre, head.box)
        if result is None:
            return
        small = blob_map.small if blob_map.small is not None else subsample(frame, blob_map.factor)
        face = result.face or result.elsewhere
        if face is not None:
            self._face = face
            moved = result.face is None or self._watch.off_centre(face, centre) or not self._face_checked
            if moved and contact:  # a hand on the face moves the detector's box too: not now
                return
            if moved:
                logger.debug("face detector re-anchors the head at %s", face.box.as_tuple())
                self._learn(frame, face.box, small, blob_map.factor)
                self._reanchor(frame, blob_map, face)
                return
            (cx, cy), (fx, fy) = self._face_c, face_centre(face)
            self._face_c = (0.5 * cx + 0.5 * fx, 0.5 * cy + 0.5 * fy)
            if head.state is TargetState.TRACKED and not contact:
                self._learn(frame, face.box, small, blob_map.factor)
            return
        if result.drop and self._face_checked:
            logger.debug("no face confirmed the head for a while: searching again")
            self._restart(forget_person=False)

    def _reanchor(self, frame: npt.NDArray[np.uint8], blob_map: BlobMap, face: FaceDetection) -> None:
        """Move the head onto a detected face, keeping the hands and the head angles."""
        assert self._watch is not None
        motion = self._motion
        blob_map = self._blobs(
            frame,
            blob_map.factor,
            blob_map.small if blob_map.small is not None else subsample(frame, blob_map.factor),
        )
        if self._start_head(frame, blob_map, None, min_features=0, face_box=face.box, keep_angles=True):
            self._watch.found(face, frame)
            self._face_checked = True
            self._face_c = face_centre(face)
            self._motion = motion

    def _track_head(
        self,
        frame: npt.NDArray[np.uint8],
        blob_map: BlobMap,
        counts: npt.NDArray[np.int64],
        head_label: int,
        hand_labels: set[int],
        search: Box,
        contact: bool,
    ) -> bool:
        cfg = self.config.motion
        head = self._head
        labels = [head_label] if head_label else []
        areas = blob_map.label_cells
        for label in np.nonzero(counts)[0]:
            if label and label != head_label and label not in hand_labels:
                if counts[label] >= 0.5 * areas[label]:
                    labels.append(int(label))
        region = grow_region(frame, blob_map, labels, search, self._skin)
        if region.area_px < cfg.min_head_area_fraction * head.ref_area_px:
            head.missed += 1
            if head.missed > cfg.head_max_predicted_frames:
                logger.debug("head lost: searching again")
                self._restart(forget_person=False)
                return False
            head.coast(cfg.predicted_velocity_decay, state=TargetState.PREDICTED, confidence=0.3)
            self._motion = self._head_motion.hold()
            self._face_mean = (math.nan, math.nan)  # no equation-1 step across a missed frame
            self._features.prepare(frame, head.box)
            self._hands.coast_all()
            return False
        head.missed = 0
        self._regions.append(region)
        alpha = cfg.velocity_smoothing
        measured = self._head_box_of(region.box)
        if not contact and not self._plausible_head_size(measured):
            contact = True  # an arm or hand merged with the head's blob: keep the size
        if not contact and region.within(self._smoothed_head_box(measured, keep=True)).is_empty:
            contact = True  # no face skin inside the head box: hold it
        if contact:
            dx, dy = self._step.median_displacement()
            if self._step.tracked < self.config.head_motion.min_features:
                dx, dy = 0.0, 0.0
            box = head.box.shifted(dx, dy)
            base = self._face_mean if math.isfinite(self._face_mean[0]) else tuple(head.point.tolist())
            mean = (base[0] + dx, base[1] + dy)
            head.measure(mean, box, box, state=TargetState.OCCLUDED, confidence=0.7, alpha=alpha)
            self._motion = self._head_motion.hold()
            self._features.prepare(frame, box, region.within(box).without(self._hands.boxes()))
        else:
            box = self._smoothed_head_box(measured)
            face = region.within(box)
            mean, area = face.centroid, face.area_px
            previous_mean = self._face_mean
            head.measure(mean, box, box, state=TargetState.TRACKED, confidence=1.0, alpha=alpha)
            head.ref_area_px = 0.9 * head.ref_area_px + 0.1 * area
            self._motion = self._head_motion.update(
                self._step, previous_mean, mean, box.width, face_height_px=box.height
            )
            self._features.prepare(frame, box, face)
        self._face_mean = (float(head.point[0]), float(head.point[1]))
        return True

    # ----------------------------------------------------------------------------- helpers
    def _head_box_of(self, region_box: Box) -> Box:
        """The head box of a head region's bounding box: cut from the top to the largest aspect."""
        width, height = float(region_box.width), float(region_box.height)
        height = min(height, self.config.motion.head_max_aspect * width)
        cx = (region_box.x0 + region_box.x1) / 2.0
        return Box.from_center(cx, region_box.y0 + height / 2.0, width, height)

    def _plausible_head_size(self, box: Box) -> bool:
        """False when the box is far wider or narrower than the tracked head (a merged arm)."""
        width = self._head_size[0]
        jump = self.config.motion.head_size_jump
        return width <= 0 or (1.0 - jump) * width <= box.width <= (1.0 + jump) * width

    def _smoothed_head_box(self, box: Box, *, keep: bool = False) -> Box:
        """The measured head box with its size smoothed over frames (the size becomes the state).

        ``keep=True`` computes the box without taking its size into the state.
        """
        width, height = float(box.width), float(box.height)
        if self._head_size[0] > 0:
            s = self.config.motion.head_size_smoothing
            width = (1 - s) * self._head_size[0] + s * width
            height = (1 - s) * self._head_size[1] + s * height
        if not keep:
            self._head_size = (width, height)
        cx = (box.x0 + box.x1) / 2.0
        return Box.from_center(cx, box.y0 + height / 2.0, width, height)

    def _observe(self, index: int, timestamp_s: float, blob_map: BlobMap) -> Observation:
        size = (blob_map.frame_width, blob_map.frame_height)
        features = self._step.current_px
        mx, my = column_median(features) if len(features) else (math.nan, math.nan)
        self._debug = FrameDebug(tuple(self._regions), features, (float(mx), float(my)), blob_map, self._face)
        head = self._head
        if not head.active:
            return Observation(index, timestamp_s, frame_size=size)
        head_obs = HeadObservation(
            head.box, self._face_centre(), head.state, (float(head.point[0]), float(head.point[1]))
        )
        m = self._motion
        return Observation(
            frame_index=index,
            timestamp_s=timestamp_s,
            status=TrackerStatus.TRACKING,
            head=head_obs,
            right_hand=self._hands.observation("right"),
            left_hand=self._hands.observation("left"),
            turn_deg=m.turn_deg,
            nick_deg=m.nick_deg,
            turn_rate_deg=m.turn_rate_deg,
            nick_rate_deg=m.nick_rate_deg,
            num_features=self._step.tracked,
            frame_size=size,
            face_status=self._face_status(),
        )

    def _face_status(self) -> FaceStatus:
        if not self._head.active:
            return FaceStatus.NO_FACE
        if self._watch is None or not self._face_checked:
            return FaceStatus.UNCHECKED
        return self._watch.status
