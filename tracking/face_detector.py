"""Face detection with OpenCV's Haar cascades: where the person is, found by shape, not by colour.

The skin-colour blobs of the paper cannot tell a face from a beige wall. A face detector can, and
once it has found the face, the skin colour of that face is learned (:mod:`tracking.skin_model`).
The detector runs at the start, after a loss and now and then to confirm the tracked head; it is
too slow for every frame (several ms on a CPU against ~1 ms for the rest of the tracker).

The cascades are the frontal-face one (``haarcascade_frontalface_default.xml``) and, for turned
heads, the profile one, run on the image and on its mirror image (it was trained on one side).
They ship in the ``opencv-contrib-python-headless`` wheel (``cv2.data.haarcascades``); OpenCV 5's
main wheel dropped the cascade classifier.

The grey image is not equalised: the cascades normalise each window's variance, and a global
equalisation flattens the contrast inside a face that is much darker or lighter than its room
(synthetic scenes: 0-3 of 20 frames of a brown face found with it, 15 without; HaGRID's photos 26
and 27 of 28, head_nodding's frames 46 and 43 of 54).

Cost is bounded by the size range searched: the grey image is scaled so that the smallest face
sought is ``window_px`` (about the cascade's 24 px window), and only sizes up to the largest face
sought are scanned.
"""

from __future__ import annotations

import functools
import logging
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np
import numpy.typing as npt

from tracking.box import Box
from tracking.exceptions import ConfigError, TrackingError

__all__ = ["FACE_CENTRE_BELOW", "FaceConfig", "FaceDetection", "FaceDetector", "face_centre"]

logger = logging.getLogger(__name__)

FRONTAL = "haarcascade_frontalface_default.xml"
PROFILE = "haarcascade_profileface.xml"


@dataclass(frozen=True)
class FaceConfig:
    """Face detector settings and when it runs.

    Attributes:
        window_px: the smallest face sought is scaled to this size before detection [work px].
        scale_step: factor between the scanned face sizes (Haar ``scaleFactor``) [-].
        min_neighbors: overlapping raw detections a face needs (Haar ``minNeighbors``) [-].
        min_face_frac: smallest face sought by a fine whole-frame search, as a fraction of the
            frame's shorter side [-].
        coarse_face_frac: smallest face sought by the other, cheaper whole-frame searches [-].
        max_face_frac: largest face sought, as a fraction of the frame's shorter side [-].
        profile: the detector may also run the profile cascade (both directions) when no frontal
            face is found: on confirmations after a miss and on the whole-frame search after
            ``confirm_misses`` misses (the scheduled searches are frontal only).
        min_weight: frontal detections whose cascade level weight is below this are dropped [-].
        search_every: while no head is tracked, the whole frame is searched every this many
            frames [-].
        confirm_every: while a head is tracked, it is confirmed around its box every this many
            frames (and the skin model updated) [-].
        confirm_misses: after this many confirmations in a row without a face the whole frame is
            searched; after twice as many the head is dropped [-].
        recenter: a confirmed face this far from the head point re-anchors the head there [face
            widths].
        min_face_px: faces narrower than this are tracked but reported too small [px].
        min_face_luma: faces whose skin median luma is below this are reported too dark
            [code value].
    """

    window_px: int = 24
    scale_step: float = 1.1
    min_neighbors: int = 4
    min_face_frac: float = 0.05
    coarse_face_frac: float = 0.12
    max_face_frac: float = 0.9
    profile: bool = True
    min_weight: float = 0.0
    search_every: int = 12
    confirm_every: int = 25
    confirm_misses: int = 6
    recenter: float = 0.35
    min_face_px: int = 40
    min_face_luma: int = 45

    def __post_init__(self) -> None:
        for name in ("search_every", "confirm_every", "confirm_misses"):
            if getattr(self, name) < 1:
                raise ConfigError(f"face.{name} must be >= 1, got {getattr(self, name)}")
        if self.window_px < 20:
            raise ConfigError(f"face.window_px must be >= 20 (the cascades' window), got {self.window_px}")
        if not self.scale_step > 1.0:
            raise ConfigError(f"face.scale_step must be > 1, got {self.scale_step}")
        if self.min_neighbors < 0:
            raise ConfigError(f"face.min_neighbors must be >= 0, got {self.min_neighbors}")
        if not 0 < self.min_face_frac <= self.coarse_face_frac <= self.max_face_frac <= 2:
            raise ConfigError(
                "face: need 0 < min_face_frac <= coarse_face_frac <= max_face_frac <= 2, got "
                f"{self.min_face_frac}, {self.coarse_face_frac} and {self.max_face_frac}"
            )


@dataclass(frozen=True)
class FaceDetection:
    """One detected face.

    Attributes:
        box: the face box (brows to chin, about square) [px].
        weight: the cascade's confidence (level weight; larger is surer) [-].
        profile: True when found by the profile cascade (a turned head).
        scan_min_px: the smallest face the search that found it looked for [px]: it sets the scale
            the image was scanned at; the cascades find a face again most surely at that scale.
    """

    box: Box
    weight: float
    profile: bool = False
    scan_min_px: float = 0.0


FACE_CENTRE_BELOW = 0.08
"""The face's centre lies this many box widths below the centre of the frontal cascade's box: the
box reaches from the brows to below the mouth. Measured against MediaPipe's face-mesh centre: 0.06 to
0.11 (median per clip) on eight shared clips, 0.07 on the 26 HaGRID photos it finds [-]."""


def face_centre(face: FaceDetection) -> tuple[float, float]:
    """The centre of a detected face [px] (:data:`FACE_CENTRE_BELOW`)."""
    cx, cy = face.box.center
    return (cx, cy + FACE_CENTRE_BELOW * face.box.width)


@functools.lru_cache(maxsize=4)
def _cascade(name: str) -> cv2.CascadeClassifier:
    folder = getattr(getattr(cv2, "data", None), "haarcascades", "")
    if not hasattr(cv2, "CascadeClassifier") or not folder:
        raise TrackingError(
            "OpenCV has no Haar cascade classifier: install opencv-contrib-python-headless "
            f"(found OpenCV {cv2.__version__} without it)"
        )
    path = Path(folder) / name
    cascade = cv2.CascadeClassifier(str(path))
    if cascade.empty():
        raise TrackingError(f"cannot load the face cascade {path}")
    return cascade


class FaceDetector:
    """Finds faces in BGR frames (or in a region of one).

    Args:
        config: the settings.

    Raises:
        TrackingError: OpenCV has no cascade classifier (the wrong OpenCV wheel).
    """

    def __init__(self, config: FaceConfig | None = None) -> None:
        self.config = config or FaceConfig()
        self._frontal = _cascade(FRONTAL)
        self._profile = _cascade(PROFILE) if self.config.profile else None

    def detect(
        self,
        frame_bgr: npt.NDArray[np.uint8],
        *,
        roi: Box | None = None,
        min_face_px: float | None = None,
        max_face_px: float | None = None,
        profile: bool = False,
    ) -> list[FaceDetection]:
        """Faces in the frame (or in ``roi``), best first.

        Args:
            frame_bgr: (H, W, 3) uint8 BGR frame.
            roi: search only this box [px]; clipped to the frame.
            min_face_px: smallest face width sought [px] (default: ``min_face_frac`` of the frame).
            max_face_px: largest face width sought [px] (default: ``max_face_frac`` of the frame).
            profile: also run the profile cascade when no frontal face is found (if configured).

        Returns:
            The detections, sorted by weight (frontal before profile).
        """
        c = self.config
        height, width = frame_bgr.shape[:2]
        short = min(width, height)
        box = Box(0, 0, width, height) if roi is None else roi.clipped(width, height)
        lo = c.min_face_frac * short if min_face_px is None else float(min_face_px)
        hi = c.max_face_frac * short if max_face_px is None else float(max_face_px)
        hi = min(hi, box.width, box.height)
        lo = max(lo, 1.0)
        if box.is_empty or hi < lo:
            return []
        scale = min(1.0, c.window_px / lo)
        view = frame_bgr[box.y0 : box.y1, box.x0 : box.x1]
        grey = np.asarray(cv2.cvtColor(view, cv2.COLOR_BGR2GRAY), np.uint8)
        if scale < 1.0:
            size = (max(1, round(box.width * scale)), max(1, round(box.height * scale)))
            grey = np.asarray(cv2.resize(grey, size, interpolation=cv2.INTER_AREA), np.uint8)
        min_px = max(20, int(lo * scale))
        max_px = max(min_px, int(np.ceil(hi * scale)))
        found = self._run(self._frontal, grey, min_px, max_px, flip=False)
        faces = [FaceDetection(_to_frame(r, scale, box), w, False, lo) for r, w in found if w >= c.min_weight]
        if not faces and profile and self._profile is not None:
            for flip in (False, True):
                found = self._run(self._profile, grey, min_px, max_px, flip=flip)
                faces += [FaceDetection(_to_frame(r, scale, box), w, True, lo) for r, w in found]
        faces.sort(key=lambda f: (f.profile, -f.weight))
        return _suppress(faces)

    def _run(
        self,
        cascade: cv2.CascadeClassifier,
        grey: npt.NDArray[np.uint8],
        min_px: int,
        max_px: int,
        *,
        flip: bool,
    ) -> list[tuple[tuple[int, int, int, int], float]]:
        image = cv2.flip(grey, 1) if flip else grey
        rects, _, weights = cascade.detectMultiScale3(
            image,
            scaleFactor=self.config.scale_step,
            minNeighbors=self.config.min_neighbors,
            minSize=(min_px, min_px),
            maxSize=(max_px, max_px),
            outputRejectLevels=True,
        )
        out = []
        w_img = image.shape[1]
        boxes, levels = np.asarray(rects).reshape(-1, 4), np.asarray(weights).ravel()
        for (x, y, w, h), weight in zip(boxes, levels, strict=True):
            x = w_img - x - w if flip else x
            out.append(((int(x), int(y), int(w), int(h)), float(weight)))
        return out


def _to_frame(rect: tuple[int, int, int, int], scale: float, roi: Box) -> Box:
    x, y, w, h = rect
    return Box(
        int(round(roi.x0 + x / scale)),
        int(round(roi.y0 + y / scale)),
        int(round(roi.x0 + (x + w) / scale)),
        int(round(roi.y0 + (y + h) / scale)),
    )


def _suppress(faces: list[FaceDetection]) -> list[FaceDetection]:
    """Drop detections whose centre lies inside a better one (one face found twice)."""
    kept: list[FaceDetection] = []
    for face in faces:
        cx, cy = face.box.center
        if not any(k.box.contains(cx, cy) for k in kept):
            kept.append(face)
    return kept
