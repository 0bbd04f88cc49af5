"""Draws what the paper's figures show on a copy of a BGR frame.

Head and hand boxes (Fig. 5-7), the segmented skin pixels tinted (Fig. 2, 7), the facial feature
markers and the big cross at their median (Fig. 3), labels R and L for the person's hands, the face
detector's box on the frames it ran, and a status line with turn, nick and the face status.
"""

from __future__ import annotations

import math

import cv2
import numpy as np
import numpy.typing as npt

from tracking.box import Box
from tracking.frames import check_frame
from tracking.observation import HandObservation, Observation, TargetState
from tracking.tracker import FrameDebug

__all__ = ["draw_overlay"]

HEAD_COLOUR = (255, 200, 0)
RIGHT_COLOUR = (0, 0, 255)
LEFT_COLOUR = (0, 200, 0)
SKIN_TINT = (255, 0, 255)
FEATURE_COLOUR = (0, 255, 255)
MEDIAN_COLOUR = (255, 255, 255)
FACE_COLOUR = (0, 140, 255)
_STATE_MARK = {
    TargetState.TRACKED: "",
    TargetState.OCCLUDED: "(occ)",
    TargetState.PREDICTED: "(pred)",
    TargetState.LOST: "",
}


def draw_overlay(
    frame_bgr: npt.NDArray[np.uint8],
    observation: Observation,
    debug: FrameDebug | None = None,
    *,
    tint: float = 0.45,
) -> npt.NDArray[np.uint8]:
    """Annotate a copy of the frame with the observation (and the tracker's debug data).

    Args:
        frame_bgr: (H, W, 3) uint8 BGR frame the observation was made on; not modified.
        observation: the tracker's result for that frame.
        debug: :attr:`tracking.Tracker.debug` of that frame, for skin pixels and features.
        tint: opacity of the skin tint, in [0, 1].

    Returns:
        A new (H, W, 3) uint8 BGR image.
    """
    out = check_frame(frame_bgr).copy()
    scale = max(out.shape[1] / 640.0, 0.5)
    if debug is not None:
        _tint_regions(out, debug, tint)
        for x, y in debug.features_px:
            cv2.drawMarker(out, (int(x), int(y)), FEATURE_COLOUR, cv2.MARKER_TILTED_CROSS, 6, 1)
        mx, my = debug.feature_median_px
        if math.isfinite(mx) and math.isfinite(my):
            size = int(24 * scale)
            cv2.drawMarker(out, (int(mx), int(my)), MEDIAN_COLOUR, cv2.MARKER_CROSS, size, 2)
        if debug.face is not None:  # the face detector ran on this frame and found this face
            _box(out, debug.face.box, FACE_COLOUR, 1)
    head = observation.head
    if not head.box.is_empty:
        _box(out, head.box, HEAD_COLOUR, 2)
        cx, cy = head.face_center_px
        if math.isfinite(cx):
            cv2.circle(out, (int(cx), int(cy)), max(int(3 * scale), 2), HEAD_COLOUR, -1)
    for label, hand, colour in (
        ("R", observation.right_hand, RIGHT_COLOUR),
        ("L", observation.left_hand, LEFT_COLOUR),
    ):
        _hand(out, label, hand, colour, scale)
    text = (
        f"#{observation.frame_index} {observation.status.value}  turn {observation.turn_deg:+.1f}"
        f"  nick {observation.nick_deg:+.1f} deg  features {observation.num_features}"
        f"  face {observation.face_status.value}"
    )
    cv2.putText(out, text, (8, int(20 * scale)), cv2.FONT_HERSHEY_SIMPLEX, 0.5 * scale, (0, 0, 0), 3)
    cv2.putText(out, text, (8, int(20 * scale)), cv2.FONT_HERSHEY_SIMPLEX, 0.5 * scale, (255, 255, 255), 1)
    return out


def _tint_regions(out: npt.NDArray[np.uint8], debug: FrameDebug, tint: float) -> None:
    height, width = out.shape[:2]
    for region in debug.regions:
        roi = region.roi
        if region.is_empty or roi != roi.clipped(width, height):
            continue
        view = out[roi.y0 : roi.y1, roi.x0 : roi.x1]
        # Blend the whole box with the tint colour, then copy the blend back under the mask only:
        # two OpenCV passes instead of boolean indexing and float arithmetic on the skin pixels.
        blend = cv2.addWeighted(view, 1.0 - tint, np.full_like(view, SKIN_TINT), tint, 0.0)
        cv2.copyTo(blend, region.full_mask(), view)


def _box(out: npt.NDArray[np.uint8], box: Box, colour: tuple[int, int, int], thickness: int) -> None:
    cv2.rectangle(out, (box.x0, box.y0), (box.x1 - 1, box.y1 - 1), colour, thickness)


def _hand(
    out: npt.NDArray[np.uint8],
    label: str,
    hand: HandObservation,
    colour: tuple[int, int, int],
    scale: float,
) -> None:
    if not hand.is_known:
        return
    x, y = hand.point_px
    if not (math.isfinite(x) and math.isfinite(y)):
        return
    if not hand.box.is_empty:
        _box(out, hand.box, colour, 1 if hand.state is not TargetState.TRACKED else 2)
    cv2.circle(out, (int(x), int(y)), max(int(4 * scale), 2), colour, -1)
    text = label + _STATE_MARK[hand.state]
    org = (int(x) + 6, int(y) - 6)
    cv2.putText(out, text, org, cv2.FONT_HERSHEY_SIMPLEX, 0.6 * scale, (0, 0, 0), 3)
    cv2.putText(out, text, org, cv2.FONT_HERSHEY_SIMPLEX, 0.6 * scale, colour, 2)
