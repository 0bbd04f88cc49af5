"""Scores of a tracked clip against a reference track (MediaPipe Holistic's, in the shared data).

The reference is a model's output, not ground truth: it says whether a face or a hand is in view and
roughly where. The scores are therefore rates and medians, in % of the frame height:

- head: **recall** (frames where the reference finds a face and the tracker reports a head),
  **false-positive rate** (frames where the reference finds no face and the tracker reports a head),
  and the median **error** of the tracker's face centre against the reference's face centre;
- per hand: **coverage** (frames where the reference's hand model finds that hand and the tracker
  reports it), the median **error** there, and the **ghost** rate (frames where the reference finds
  no such hand and the tracker reports one).

"Reports" means any state but LOST: a PREDICTED or OCCLUDED hand drives the avatar too. Right and
left are the person's on both sides. The reference format is described in ``shared/data/README.md``
(``<clip>.mp.json``: per frame ``face_center``, ``l_hand``, ``r_hand`` in pixels when found).
"""

from __future__ import annotations

import json
import math
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from tracking.exceptions import TracksFormatError
from tracking.observation import TargetState
from tracking.tracks_csv import TrackRow

__all__ = ["ClipScore", "HandScore", "HeadScore", "ReferenceFrame", "read_reference", "score_clip"]

SIDES = ("right", "left")


@dataclass(frozen=True)
class ReferenceFrame:
    """One frame of a reference track (NaN where the reference found nothing).

    Attributes:
        face: face centre (x, y) [px].
        right_hand: the person's right hand centre (x, y) [px].
        left_hand: the person's left hand centre (x, y) [px].
    """

    face: tuple[float, float]
    right_hand: tuple[float, float]
    left_hand: tuple[float, float]

    def hand(self, side: str) -> tuple[float, float]:
        """The person's ``"right"`` or ``"left"`` hand."""
        return self.right_hand if side == "right" else self.left_hand


_NAN2 = (math.nan, math.nan)


def _point(value: object) -> tuple[float, float]:
    if isinstance(value, (list, tuple)) and len(value) >= 2:
        return (float(value[0]), float(value[1]))
    return _NAN2


def read_reference(path: str | Path) -> list[ReferenceFrame]:
    """Read a MediaPipe reference track (``<clip>.mp.json``), one record per frame in order.

    Raises:
        TracksFormatError: the file cannot be read or is not such a track.
    """
    path = Path(path)
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
        frames = data["frames"]
    except (OSError, ValueError, KeyError, TypeError) as err:
        raise TracksFormatError(path, None, f"not a reference track ({{'frames': [...]}}): {err}") from err
    out = []
    for item in frames:
        if not isinstance(item, dict):
            raise TracksFormatError(path, None, f"a frame is {type(item).__name__}, expected an object")
        out.append(
            ReferenceFrame(
                _point(item.get("face_center")), _point(item.get("r_hand")), _point(item.get("l_hand"))
            )
        )
    return out


@dataclass(frozen=True)
class HeadScore:
    """Head scores of one clip (NaN where the rate has no frames to count).

    Attributes:
        frames_with_face: frames where the reference finds a face [-].
        recall: share of those where the tracker reports a head [-].
        false_positive_rate: share of the frames without a reference face where it reports one [-].
        error_pct: median distance of the face centres, in % of the frame height [%].
    """

    frames_with_face: int
    recall: float
    false_positive_rate: float
    error_pct: float


@dataclass(frozen=True)
class HandScore:
    """One hand's scores on one clip (NaN where the rate has no frames to count).

    Attributes:
        frames_in_view: frames where the reference's hand model finds this hand [-].
        coverage: share of those where the tracker reports the hand [-].
        error_pct: median distance of the hand points there, in % of the frame height [%].
        ghost_rate: share of the frames without the reference hand where the tracker reports one [-].
    """

    frames_in_view: int
    coverage: float
    error_pct: float
    ghost_rate: float


@dataclass(frozen=True)
class ClipScore:
    """Scores of one clip.

    Attributes:
        frames: frames compared (the shorter of the two tracks) [-].
        head: the head's scores.
        hands: the hands' scores by side (``"right"``, ``"left"``).
    """

    frames: int
    head: HeadScore
    hands: dict[str, HandScore]


def _rate(hits: int, total: int) -> float:
    return hits / total if total else math.nan


def _median_pct(distances: list[float], frame_height: float) -> float:
    return float(np.median(distances)) / frame_height * 100.0 if distances else math.nan


def _known(p: tuple[float, float]) -> bool:
    return math.isfinite(p[0]) and math.isfinite(p[1])


def score_clip(rows: Sequence[TrackRow], reference: Sequence[ReferenceFrame], frame_height: int) -> ClipScore:
    """Score tracked rows against a reference, frame by frame (aligned by index).

    Args:
        rows: the tracker's rows (``tracks.csv``), in frame order.
        reference: the reference frames, in frame order.
        frame_height: height of the frames both tracks are in [px].

    Returns:
        The :class:`ClipScore`.
    """
    n = min(len(rows), len(reference))
    height = float(max(frame_height, 1))
    face_hits = face_frames = fp_hits = 0
    face_errors: list[float] = []
    hand_counts = {side: [0, 0, 0, 0] for side in SIDES}  # in view, covered, no ref, ghosts
    hand_errors: dict[str, list[float]] = {side: [] for side in SIDES}
    for row, ref in zip(rows[:n], reference[:n], strict=True):
        head = (row.head_x, row.head_y)
        reported = row.head_state is not TargetState.LOST and _known(head)
        if _known(ref.face):
            face_frames += 1
            if reported:
                face_hits += 1
                face_errors.append(math.dist(head, ref.face))
        elif reported:
            fp_hits += 1
        for side in SIDES:
            point = (getattr(row, f"{side}_hand_x"), getattr(row, f"{side}_hand_y"))
            state = getattr(row, f"{side}_hand_state")
            has = state is not TargetState.LOST and _known(point)
            counts, ref_point = hand_counts[side], ref.hand(side)
            if _known(ref_point):
                counts[0] += 1
                if has:
                    counts[1] += 1
                    hand_errors[side].append(math.dist(point, ref_point))
            else:
                counts[2] += 1
                counts[3] += int(has)
    head_score = HeadScore(
        face_frames,
        _rate(face_hits, face_frames),
        _rate(fp_hits, n - face_frames),
        _median_pct(face_errors, height),
    )
    hands = {
        side: HandScore(c[0], _rate(c[1], c[0]), _median_pct(hand_errors[side], height), _rate(c[3], c[2]))
        for side, c in hand_counts.items()
    }
    return ClipScore(n, head_score, hands)
