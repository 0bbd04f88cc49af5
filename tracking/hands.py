"""The person's two hands between frames: start, update by association result, re-acquisition.

Per frame, each active hand is updated by how it relates to this frame's blobs
(:class:`tracking.association.MatchKind`); the hand point of a region is always its hand part
(:func:`tracking.hand_point.hand_point`), so a bare forearm's blob gives the hand's own centre:

- OWN: its skin region is grown at full resolution inside the blob's box. TRACKED; but when the hand
  end touches the head's blob, the hand goes on over the face: OCCLUDED, as for ON_FACE.
- ON_FACE (paper, section 3): the hand (or arm) is merged with the head's blob. Only the skin
  outside the head box (and the neck below it) counts: the head-blob pixels in the hand's search
  box outside that zone are the visible arm, and its hand part gives the point while it is large
  enough; else the hand is held. OCCLUDED.
- SHARED (two hands in one blob): when the blob has about the area of both hands' usual regions,
  the hands touch side by side: its pixels are split by the bisector of the two predicted points and
  each side gives its hand's point (TRACKED: measured from its own pixels). When it is clearly
  smaller, they overlap (crossing hands): the predictions coast at constant velocity, clamped to the
  blob, and the bisector split gives the reported points. OCCLUDED.
- NONE: extrapolated with a decaying velocity for a few frames (PREDICTED), then LOST.

Each hand also keeps its arm's body end (elbow or shoulder) from frame to frame: it tells which end
of an arm blob is the hand (:func:`tracking.hand_point.hand_end`), also through frames where the
forearm points at the camera and its blob is compact.

A LOST hand is re-acquired from any unused blob that passes
:func:`tracking.initialisation.is_hand_candidate`: with both hands lost, two candidates are assigned
by image side (image left = the person's right) and one by its side of the face; with one hand lost,
the candidate must lie on that hand's side of the other hand.
"""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np
import numpy.typing as npt

from tracking.association import HandMatch, HandPrediction, MatchKind
from tracking.blobs import Blob, BlobMap, Region, grow_region
from tracking.box import Box
from tracking.config import TrackerConfig
from tracking.hand_point import HandPart, hand_point
from tracking.initialisation import is_hand_candidate, neck_zone
from tracking.observation import LOST_HAND, HandObservation, TargetState
from tracking.skin import SkinClassifier
from tracking.targets import Track, shoulder_point

__all__ = ["SIDES", "HandTracks", "face_zone"]

SIDES = ("right", "left")
"""The person's sides, in the order hands are handled."""

TOUCH_AREA_FRACTION = 0.85
"""Two hands in one blob touch side by side (rather than overlap) when the blob has at least this
fraction of the sum of their usual region areas [-]."""

TOUCH_REACH = 0.3
"""A hand that was on the face still touches it when its hand part is this close to the head's
blob [hand lengths] (else two cells)."""

_NAN2 = (math.nan, math.nan)


def _xy(track: Track) -> tuple[float, float]:
    x, y = track.point.tolist()
    return (x, y)


def face_zone(head_box: Box) -> list[Box]:
    """The head box and the neck below it: skin there is the person's, never a hand's [px]."""
    return [head_box, neck_zone(head_box)]


class HandTracks:
    """State and update rules of both hands (internal to :class:`tracking.Tracker`).

    Args:
        config: the tracker settings.
    """

    def __init__(self, config: TrackerConfig) -> None:
        self.config = config
        # an arm that leaves the frame at its hand end: the adaptive modes report its visible end as
        # OCCLUDED (the hand is behind the frame's edge), the paper's mode as TRACKED
        self._cut_state = TargetState.OCCLUDED if config.skin.mode != "fixed" else TargetState.TRACKED
        self.reset()

    def reset(self) -> None:
        """Both hands LOST."""
        self.tracks = {side: Track() for side in SIDES}
        self.reported: dict[str, tuple[float, float]] = {side: _NAN2 for side in SIDES}
        self.roots: dict[str, tuple[float, float]] = {side: _NAN2 for side in SIDES}
        self.region_areas: dict[str, float] = {side: 0.0 for side in SIDES}
        self._frame_size: tuple[int, int] | None = None

    def boxes(self) -> list[Box]:
        """Boxes of the active hands' hand parts [px]."""
        return [t.box for t in self.tracks.values() if t.active]

    def predictions(self, min_margin_px: float) -> dict[str, HandPrediction]:
        """Predicted point, box and search box of each active hand."""
        margin = self.config.motion.search_margin
        return {
            side: HandPrediction(
                track.predicted_point(),
                track.box.shifted(*track.velocity),
                track.search_box(margin, min_margin_px),
            )
            for side, track in self.tracks.items()
            if track.active
        }

    def observation(self, side: str) -> HandObservation:
        """The plain-data record of one hand in this frame."""
        track = self.tracks[side]
        if not track.active:
            return LOST_HAND
        return HandObservation(self.reported[side], track.box, round(track.confidence, 3), track.state)

    def start(
        self,
        frame: npt.NDArray[np.uint8],
        blob_map: BlobMap,
        side: str,
        blob: Blob,
        head: Track,
        skin: SkinClassifier,
    ) -> Region | None:
        """Begin tracking a hand on a blob; returns its region (None when it has no pixel)."""
        self._frame_size = (blob_map.frame_width, blob_map.frame_height)
        region = grow_region(frame, blob_map, [blob.label], blob.box.expanded(blob_map.factor), skin)
        if region.is_empty:
            return None
        part = self._hand_part(region, head, side, predicted=False)
        self.tracks[side].start(part.point, part.box, region.box, part.area_px)
        if part.cut:
            self.tracks[side].state = self._cut_state
        self.reported[side] = part.point
        self.roots[side] = part.root
        self.region_areas[side] = region.area_px
        return region

    def coast_all(self) -> None:
        """The head was missed: every active hand is extrapolated, and lost after a few frames."""
        cfg = self.config.motion
        for side, track in self.tracks.items():
            if track.active:
                track.missed += 1
                if track.missed > cfg.max_predicted_frames:
                    self._lose(side)
                    continue
                track.coast(cfg.predicted_velocity_decay, state=TargetState.PREDICTED, confidence=0.2)
                self.reported[side] = _xy(track)

    def update(
        self,
        frame: npt.NDArray[np.uint8],
        blob_map: BlobMap,
        matches: dict[str, HandMatch],
        head_label: int,
        head: Track,
        skin: SkinClassifier,
    ) -> list[Region]:
        """Update the active hands from this frame's association; returns the grown regions."""
        self._frame_size = (blob_map.frame_width, blob_map.frame_height)
        regions: list[Region] = []
        shared = [s for s, m in matches.items() if m.kind is MatchKind.SHARED]
        if len(shared) == 2 and matches["right"].blob is not None:
            regions += self._update_shared(frame, blob_map, matches["right"].blob, head, skin)
        for side, match in matches.items():
            if side in shared:
                continue
            if match.kind is MatchKind.OWN and match.blob is not None:
                region = self._update_own(frame, blob_map, side, match.blob, head_label, head, skin)
                if region is not None:
                    regions.append(region)
                    continue
            if match.kind is MatchKind.ON_FACE:
                regions += self._update_on_face(frame, blob_map, side, [head_label], head, skin)
            else:
                self._update_unseen(side)
        return regions

    # ----------------------------------------------------------------------------- per case
    def _update_own(
        self,
        frame: npt.NDArray[np.uint8],
        blob_map: BlobMap,
        side: str,
        blob: Blob,
        head_label: int,
        head: Track,
        skin: SkinClassifier,
    ) -> Region | None:
        region = grow_region(frame, blob_map, [blob.label], blob.box.expanded(blob_map.factor), skin)
        if region.is_empty:
            return None
        part = self._hand_part(region, head, side)
        track = self.tracks[side]
        reach = 2.0 * blob_map.factor
        if track.state is TargetState.OCCLUDED:  # coming off the face: the wrist may be dark
            reach = max(reach, TOUCH_REACH * self.config.motion.hand_length * head.box.width)
        if head_label and self._touches(blob_map, part.box, head_label, reach):
            regions = self._update_on_face(frame, blob_map, side, [blob.label, head_label], head, skin)
            return regions[0] if regions else region
        self._measure(side, part, region, self._cut_state if part.cut else TargetState.TRACKED)
        return region

    def _update_on_face(
        self,
        frame: npt.NDArray[np.uint8],
        blob_map: BlobMap,
        side: str,
        labels: list[int],
        head: Track,
        skin: SkinClassifier,
    ) -> list[Region]:
        cfg = self.config.motion
        track = self.tracks[side]
        track.missed += 1
        if track.missed > cfg.max_occluded_frames:
            self._lose(side)
            return []
        roi = track.search_box(cfg.search_margin, 2 * blob_map.factor)
        region = grow_region(frame, blob_map, labels, roi, skin, exclude=face_zone(head.box))
        usual = max(track.ref_area_px, cfg.min_hand_area_fraction * head.ref_area_px)
        if not region.is_empty:
            part = self._hand_part(region, head, side)
            visible = part.area_px / max(usual, 1.0)
            if visible >= cfg.min_visible_fraction:
                confidence = 0.3 + 0.4 * min(1.0, visible)
                self._measure(side, part, region, TargetState.OCCLUDED, confidence=confidence)
                return [region]
        track.coast(cfg.predicted_velocity_decay, state=TargetState.OCCLUDED, confidence=0.2)
        self.reported[side] = _xy(track)
        return []

    def _update_unseen(self, side: str) -> None:
        cfg = self.config.motion
        track = self.tracks[side]
        decay = cfg.predicted_velocity_decay
        if track.state is TargetState.OCCLUDED:  # its occluded frames do not count as unseen
            track.missed = 0
        track.missed += 1
        if track.missed > cfg.max_predicted_frames:
            self._lose(side)
            return
        track.coast(decay, state=TargetState.PREDICTED, confidence=0.5 * decay**track.missed)
        self.reported[side] = _xy(track)

    def _update_shared(
        self,
        frame: npt.NDArray[np.uint8],
        blob_map: BlobMap,
        blob: Blob,
        head: Track,
        skin: SkinClassifier,
    ) -> list[Region]:
        region = grow_region(frame, blob_map, [blob.label], blob.box.expanded(blob_map.factor), skin)
        if region.is_empty:
            for side in SIDES:
                self._update_unseen(side)
            return []
        right, left = self.tracks["right"], self.tracks["left"]
        p_right = np.asarray(right.predicted_point())
        p_left = np.asarray(left.predicted_point())
        usual = self.region_areas["right"] + self.region_areas["left"]
        normal = p_left - p_right
        if region.area_px >= TOUCH_AREA_FRACTION * usual and np.hypot(*normal) > 1.0:
            halves = dict(zip(SIDES, region.split((p_right + p_left) / 2.0, normal), strict=True))
            parts = {s: self._hand_part(halves[s], head, s) for s in SIDES if not halves[s].is_empty}
            if len(parts) == 2:
                for side, part in parts.items():
                    self._measure(side, part, halves[side], TargetState.TRACKED, confidence=0.8)
                return [region]
        self._coast_overlapping(blob, region)
        return [region]

    def _coast_overlapping(self, blob: Blob, region: Region) -> None:
        """Crossing hands: constant-velocity predictions clamped to the blob, split by the bisector."""
        cfg = self.config.motion
        right, left = self.tracks["right"], self.tracks["left"]
        for track in (right, left):
            track.missed += 1
            p = track.point + track.velocity
            clamped = np.clip(p, [blob.box.x0, blob.box.y0], [blob.box.x1 - 1, blob.box.y1 - 1])
            track.velocity[clamped != p] = 0.0
            track.box = track.box.shifted(*(clamped - track.point))
            track.region_box = track.region_box.shifted(*(clamped - track.point))
            track.point = clamped
            track.state, track.confidence = TargetState.OCCLUDED, 0.5
        for side in SIDES:
            self.reported[side] = _xy(self.tracks[side])
        normal = left.point - right.point
        if not np.any(normal):
            normal = np.array([1.0, 0.0])
        for side, half in zip(SIDES, region.split((right.point + left.point) / 2.0, normal), strict=True):
            if not half.is_empty:
                self.reported[side] = half.centroid
        for side in SIDES:
            if self.tracks[side].missed > cfg.max_occluded_frames:
                self._lose(side)

    # ----------------------------------------------------------------------------- helpers
    def _measure(
        self,
        side: str,
        part: HandPart,
        region: Region,
        state: TargetState,
        *,
        confidence: float | None = None,
    ) -> None:
        cfg = self.config.motion
        track = self.tracks[side]
        if confidence is None:
            confidence = min(1.0, part.area_px / max(track.ref_area_px, 1.0))
        track.measure(
            part.point,
            part.box,
            region.box,
            state=state,
            confidence=confidence,
            alpha=cfg.velocity_smoothing,
        )
        self.reported[side] = part.point
        if all(map(math.isfinite, part.root)):  # a compact (foreshortened) blob keeps the last body end
            self.roots[side] = part.root
        if state is TargetState.TRACKED or part.cut:
            track.missed = 0
        if state is TargetState.TRACKED:
            track.ref_area_px = 0.8 * track.ref_area_px + 0.2 * part.area_px
            self.region_areas[side] = 0.8 * self.region_areas[side] + 0.2 * region.area_px

    def _lose(self, side: str) -> None:
        self.tracks[side].lose()
        self.reported[side] = _NAN2
        self.roots[side] = _NAN2

    def _hand_part(self, region: Region, head: Track, side: str, *, predicted: bool = True) -> HandPart:
        track = self.tracks[side]
        return hand_point(
            region,
            shoulder_point(_xy(head), head.box.width, side, self.config.motion),
            self.config.motion.hand_length * max(head.box.width, 1),
            predicted=track.predicted_point() if predicted and track.active else None,
            root=self.roots[side] if predicted and track.active else None,
            frame_size=self._frame_size,
        )

    @staticmethod
    def _touches(blob_map: BlobMap, box: Box, label: int, reach_px: float) -> bool:
        """True when cells of blob ``label`` lie within ``reach_px`` of ``box``."""
        return bool(blob_map.label_counts(box.expanded(reach_px))[label] > 0)

    def reacquire(
        self,
        frame: npt.NDArray[np.uint8],
        blob_map: BlobMap,
        used: set[int],
        head: Track,
        skin: SkinClassifier,
        *,
        plausible: Callable[[BlobMap, Blob], bool] | None = None,
    ) -> list[Region]:
        """Start LOST hands on unused hand-candidate blobs; returns the new hands' regions.

        Args:
            frame: the frame.
            blob_map: its blobs.
            used: labels of blobs taken by the head and the tracked hands.
            head: the head's track.
            skin: the skin classifier.
            plausible: a further test a candidate blob must pass (the adaptive modes' reach and
                motion rules), or None.
        """
        lost = [side for side in SIDES if not self.tracks[side].active]
        if not lost or not head.active:
            return []
        searches = [p.search for p in self.predictions(2 * blob_map.factor).values()]
        candidates = [
            b
            for b in blob_map.blobs
            if b.label not in used
            and is_hand_candidate(b, head.box, head.ref_area_px, self.config.init)
            and not any(b.box.overlaps(s) for s in searches)
            and (plausible is None or plausible(blob_map, b))
        ]
        if not candidates:
            return []
        candidates = sorted(candidates, key=lambda b: -b.area_px)[: len(lost)]
        assigned: dict[str, Blob] = {}
        if len(lost) == 2:
            if len(candidates) == 2:
                pair = sorted(candidates, key=lambda b: b.centroid[0])
                assigned = {"right": pair[0], "left": pair[1]}
            else:
                blob = candidates[0]
                assigned = {"right" if blob.centroid[0] < head.point[0] else "left": blob}
        else:
            side = lost[0]
            other_x = self.tracks["left" if side == "right" else "right"].point[0]
            blob = candidates[0]
            if (blob.centroid[0] < other_x) == (side == "right"):
                assigned = {side: blob}
        regions = []
        for side, blob in assigned.items():
            region = self.start(frame, blob_map, side, blob, head, skin)
            if region is not None:
                regions.append(region)
        return regions
