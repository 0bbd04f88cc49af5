"""The tracker: skin blobs to head box, hand points and head turn/nick, frame by frame.

Per frame (paper, sections 3 to 5):

1. Skin segmentation and blob recognition on the sub-sampled image (:mod:`tracking.blobs`).
2. Not tracking yet: automatic initialisation (:mod:`tracking.initialisation`).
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

import cv2
import numpy as np
import numpy.typing as npt

from tracking.association import MatchKind, match_hands
from tracking.blobs import Blob, BlobMap, Region, grow_region, recognise_blobs, subsample_factor
from tracking.box import Box
from tracking.config import TrackerConfig
from tracking.features import FaceFeatureTracker, FeatureStep, column_median
from tracking.frames import check_frame, is_too_small
from tracking.hands import SIDES, HandTracks
from tracking.head_motion import HeadMotion, HeadMotionEstimator
from tracking.initialisation import FaceConfirmer, find_person
from tracking.observation import HeadObservation, Observation, TargetState, TrackerStatus
from tracking.skin import adapt_to_samples
from tracking.targets import Track

__all__ = ["FrameDebug", "Tracker"]

logger = logging.getLogger(__name__)

_REST = HeadMotion(0.0, 0.0, 0.0, 0.0, 0.0, 0.0, False)


@dataclass(frozen=True)
class FrameDebug:
    """What the overlay draws besides the observation (arrays are not to be modified).

    Attributes:
        regions: the full-resolution skin regions grown this frame (head first).
        features_px: (n, 2) facial feature positions (x, y) in this frame [px].
        feature_median_px: median of the features (x, y) [px]; NaN when none.
        blob_map: this frame's blob recognition.
    """

    regions: tuple[Region, ...]
    features_px: npt.NDArray[np.float64]
    feature_median_px: tuple[float, float]
    blob_map: BlobMap | None


class Tracker:
    """Tracks one person's head and hands in a stream of BGR frames.

    Args:
        config: all settings; the defaults are the paper's fixed-threshold mode.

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
        self.reset()

    def reset(self) -> None:
        """Forget everything: the next frame is the first of a new stream."""
        self._frame_index = 0
        self._size: tuple[int, int] | None = None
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
        frame = check_frame(frame_bgr)
        index = self._frame_index
        self._frame_index += 1
        height, width = frame.shape[:2]
        if self._size != (width, height):
            if self._size is not None:
                logger.info("frame size changed from %s to %s: restarting", self._size, (width, height))
            self._size = (width, height)
            self._restart()
        self._debug = FrameDebug((), np.zeros((0, 2)), (math.nan, math.nan), None)
        self._motion = HeadMotion(self._motion.turn_deg, self._motion.nick_deg, 0.0, 0.0, 0.0, 0.0, False)
        if is_too_small(frame):
            self._restart()
            return Observation(index, float(timestamp_s), frame_size=(width, height))
        factor = subsample_factor(width, height, self.config.blobs.small_long_side_px)
        blob_map = recognise_blobs(
            frame,
            self._skin,
            factor=factor,
            min_area_px=self.config.blobs.min_area_frac * width * height,
        )
        self._regions: list[Region] = []
        self._step = FeatureStep(np.zeros((0, 2)), np.zeros((0, 2)))
        if self._head.active:
            self._track(frame, blob_map)
        else:
            self._initialise(frame, blob_map)
        return self._observe(index, float(timestamp_s), blob_map)

    # ----------------------------------------------------------------------------- set-up
    def _restart(self) -> None:
        self._head = Track()
        self._hands.reset()
        self._features.reset()
        self._head_motion.reset()
        self._confirmer.reset()
        self._skin = self.config.skin
        self._face_mean = (math.nan, math.nan)
        self._head_size = (0.0, 0.0)
        self._motion = _REST
        self._regions = []
        self._step = FeatureStep(np.zeros((0, 2)), np.zeros((0, 2)))
        self._debug = FrameDebug((), np.zeros((0, 2)), (math.nan, math.nan), None)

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
        self, frame: npt.NDArray[np.uint8], blob_map: BlobMap, blob: Blob, *, min_features: int
    ) -> bool:
        region = grow_region(frame, blob_map, [blob.label], blob.box.expanded(blob_map.factor), self._skin)
        if region.is_empty:
            return False
        box = self._head_box_of(region.box)
        face = region.within(box)
        mean, area = face.centroid, face.area_px
        self._features.reset()
        count = self._features.prepare(frame, box, face)
        if count < min_features:
            self._features.reset()
            return False
        self._head.start(mean, box, box, area)
        self._head_size = (float(box.width), float(box.height))
        self._face_mean = mean
        self._head_motion.reset()
        self._regions.append(region)
        if self.config.adaptive_skin:
            r, s = region.roi, region.stride
            ycrcb = cv2.cvtColor(frame[r.y0 : r.y1 : s, r.x0 : r.x1 : s], cv2.COLOR_BGR2YCrCb)
            self._skin = adapt_to_samples(self._skin, ycrcb[region.mask > 0])
        return True

    # ----------------------------------------------------------------------------- tracking
    def _track(self, frame: npt.NDArray[np.uint8], blob_map: BlobMap) -> None:
        cfg = self.config.motion
        head = self._head
        self._step = self._features.track(frame)
        predicted_head = head.box.shifted(*head.velocity)
        head_search = head.search_box(cfg.search_margin, 2 * blob_map.factor)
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
        hands, skin = self._hands, self._skin
        self._regions += hands.update(frame, blob_map, matches, head_label, head, skin)
        self._regions += hands.reacquire(frame, blob_map, hand_labels | {head_label}, head, skin)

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
                self._restart()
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
        if contact:
            dx, dy = self._step.median_displacement()
            if self._step.tracked < self.config.head_motion.min_features:
                dx, dy = 0.0, 0.0
            box = head.box.shifted(dx, dy)
            mean = (self._face_mean[0] + dx, self._face_mean[1] + dy)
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

    def _smoothed_head_box(self, box: Box) -> Box:
        """The measured head box with its size smoothed over frames (the size becomes the state)."""
        width, height = float(box.width), float(box.height)
        if self._head_size[0] > 0:
            s = self.config.motion.head_size_smoothing
            width = (1 - s) * self._head_size[0] + s * width
            height = (1 - s) * self._head_size[1] + s * height
        self._head_size = (width, height)
        cx = (box.x0 + box.x1) / 2.0
        return Box.from_center(cx, box.y0 + height / 2.0, width, height)

    def _observe(self, index: int, timestamp_s: float, blob_map: BlobMap) -> Observation:
        size = (blob_map.frame_width, blob_map.frame_height)
        features = self._step.current_px
        mx, my = column_median(features) if len(features) else (math.nan, math.nan)
        self._debug = FrameDebug(tuple(self._regions), features, (float(mx), float(my)), blob_map)
        head = self._head
        if not head.active:
            return Observation(index, timestamp_s, frame_size=size)
        head_obs = HeadObservation(head.box, (float(head.point[0]), float(head.point[1])), head.state)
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
        )
