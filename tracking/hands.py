"""The person's two hands between frames: start, update by association result, re-acquisition.

Per frame, each active hand is updated by how it relates to this frame's blobs
(:class:`tracking.association.MatchKind`):

- OWN: its skin region is grown at full resolution inside the blob's box; the hand point is the
  region's far end seen from the shoulder (:func:`tracking.targets.hand_point`). TRACKED.
- ON_FACE (paper, section 3): only the part of the predicted hand box outside the head box counts;
  its centre of gravity is the hand point while it is large enough, else the hand is held. OCCLUDED.
- SHARED (two hands in one blob): the predictions coast at constant velocity, clamped to the blob,
  and the blob's pixels are split by the bisector of the two predicted points. OCCLUDED.
- NONE: extrapolated with a decaying velocity for a few frames (PREDICTED), then LOST.

A LOST hand is re-acquired from any unused blob that passes
:func:`tracking.initialisation.is_hand_candidate`: with both hands lost, two candidates are assigned
by image side (image left = the person's right) and one by its side of the face; with one hand lost,
the candidate must lie on that hand's side of the other hand.
"""

from __future__ import annotations

import math

import numpy as np
import numpy.typing as npt

from tracking.association import HandMatch, HandPrediction, MatchKind
from tracking.blobs import Blob, BlobMap, Region, grow_region
from tracking.box import Box
from tracking.config import TrackerConfig
from tracking.initialisation import is_hand_candidate
from tracking.observation import LOST_HAND, HandObservation, TargetState
from tracking.skin import SkinConfig
from tracking.targets import Track, hand_point, shoulder_point

__all__ = ["SIDES", "HandTracks"]

SIDES = ("right", "left")
"""The person's sides, in the order hands are handled."""

_NAN2 = (math.nan, math.nan)


def _xy(track: Track) -> tuple[float, float]:
    return (float(track.point[0]), float(track.point[1]))


class HandTracks:
    """State and update rules of both hands (internal to :class:`tracking.Tracker`).

    Args:
        config: the tracker settings.
    """

    def __init__(self, config: TrackerConfig) -> None:
        self.config = config
        self.reset()

    def reset(self) -> None:
        """Both hands LOST."""
        self.tracks = {side: Track() for side in SIDES}
        self.reported: dict[str, tuple[float, float]] = {side: _NAN2 for side in SIDES}

    def boxes(self) -> list[Box]:
        """Boxes of the active hands [px]."""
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
        skin: SkinConfig,
    ) -> Region | None:
        """Begin tracking a hand on a blob; returns its region (None when it has no pixel)."""
        region = grow_region(frame, blob_map, [blob.label], blob.box.expanded(blob_map.factor), skin)
        if region.is_empty:
            return None
        point, box, area = hand_point(region, self._shoulder(head, side), self._hand_length(head))
        self.tracks[side].start(point, box, region.box, area)
        self.reported[side] = point
        return region

    def coast_all(self) -> None:
        """The head was missed: every active hand is extrapolated."""
        decay = self.config.motion.predicted_velocity_decay
        for side, track in self.tracks.items():
            if track.active:
                track.coast(decay, state=TargetState.PREDICTED, confidence=0.2)
                self.reported[side] = _xy(track)

    def update(
        self,
        frame: npt.NDArray[np.uint8],
        blob_map: BlobMap,
        matches: dict[str, HandMatch],
        head_label: int,
        head: Track,
        skin: SkinConfig,
    ) -> list[Region]:
        """Update the active hands from this frame's association; returns the grown regions."""
        regions: list[Region] = []
        shared = [s for s, m in matches.items() if m.kind is MatchKind.SHARED]
        if len(shared) == 2 and matches["right"].blob is not None:
            regions += self._update_shared(frame, blob_map, matches["right"].blob, skin)
        for side, match in matches.items():
            if side in shared:
                continue
            if match.kind is MatchKind.OWN and match.blob is not None:
                region = self._update_own(frame, blob_map, side, match.blob, head, skin)
                if region is not None:
                    regions.append(region)
                    continue
            if match.kind is MatchKind.ON_FACE:
                regions += self._update_on_face(frame, blob_map, side, head_label, head, skin)
            else:
                self._update_unseen(side)
        return regions

    def _update_own(
        self,
        frame: npt.NDArray[np.uint8],
        blob_map: BlobMap,
        side: str,
        blob: Blob,
        head: Track,
        skin: SkinConfig,
    ) -> Region | None:
        cfg = self.config.motion
        track = self.tracks[side]
        region = grow_region(frame, blob_map, [blob.label], blob.box.expanded(blob_map.factor), skin)
        if region.is_empty:
            return None
        point, box, area = hand_point(region, self._shoulder(head, side), self._hand_length(head))
        track.measure(
            point,
            box,
            region.box,
            state=TargetState.TRACKED,
            confidence=min(1.0, area / max(track.ref_area_px, 1.0)),
            alpha=cfg.velocity_smoothing,
        )
        track.missed = 0
        track.ref_area_px = 0.8 * track.ref_area_px + 0.2 * area
        self.reported[side] = point
        return region

    def _update_on_face(
        self,
        frame: npt.NDArray[np.uint8],
        blob_map: BlobMap,
        side: str,
        head_label: int,
        head: Track,
        skin: SkinConfig,
    ) -> list[Region]:
        cfg = self.config.motion
        track = self.tracks[side]
        decay = cfg.predicted_velocity_decay
        track.missed += 1
        if track.missed > cfg.max_occluded_frames:
            track.lose()
            self.reported[side] = _NAN2
            return []
        roi = track.box.shifted(*track.velocity).scaled(1.2)
        region = grow_region(frame, blob_map, [head_label], roi, skin, exclude=[head.box])
        usual = max(track.ref_area_px, cfg.min_hand_area_fraction * head.ref_area_px)
        visible = region.area_px / max(usual, 1.0)
        regions = []
        if visible >= cfg.min_visible_fraction:
            dx, dy = np.asarray(region.centroid) - track.point
            track.velocity *= decay
            track.measure(
                region.centroid,
                track.box.shifted(dx, dy),
                track.region_box.shifted(dx, dy),
                state=TargetState.OCCLUDED,
                confidence=0.3 + 0.4 * min(1.0, visible),
                alpha=None,
            )
            regions.append(region)
        else:
            track.coast(decay, state=TargetState.OCCLUDED, confidence=0.2)
        self.reported[side] = _xy(track)
        return regions

    def _update_unseen(self, side: str) -> None:
        cfg = self.config.motion
        track = self.tracks[side]
        decay = cfg.predicted_velocity_decay
        track.missed += 1
        if track.missed > cfg.max_predicted_frames:
            track.lose()
            self.reported[side] = _NAN2
            return
        track.coast(decay, state=TargetState.PREDICTED, confidence=0.5 * decay**track.missed)
        self.reported[side] = _xy(track)

    def _update_shared(
        self, frame: npt.NDArray[np.uint8], blob_map: BlobMap, blob: Blob, skin: SkinConfig
    ) -> list[Region]:
        cfg = self.config.motion
        region = grow_region(frame, blob_map, [blob.label], blob.box.expanded(blob_map.factor), skin)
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
        if not region.is_empty:
            points = region.points()
            normal = left.point - right.point
            if not np.any(normal):
                normal = np.array([1.0, 0.0])
            on_left = (points - (right.point + left.point) / 2.0) @ normal > 0
            for side, sel in (("right", ~on_left), ("left", on_left)):
                if sel.any():
                    p = points[sel].mean(axis=0)
                    self.reported[side] = (float(p[0]), float(p[1]))
        for side in SIDES:
            if self.tracks[side].missed > cfg.max_occluded_frames:
                self.tracks[side].lose()
                self.reported[side] = _NAN2
        return [] if region.is_empty else [region]

    def reacquire(
        self,
        frame: npt.NDArray[np.uint8],
        blob_map: BlobMap,
        used: set[int],
        head: Track,
        skin: SkinConfig,
    ) -> list[Region]:
        """Start LOST hands on unused hand-candidate blobs; returns the new hands' regions."""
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

    def _hand_length(self, head: Track) -> float:
        return self.config.motion.hand_length * max(head.box.width, 1)

    def _shoulder(self, head: Track, side: str) -> tuple[float, float]:
        return shoulder_point(_xy(head), head.box.width, side, self.config.motion)
