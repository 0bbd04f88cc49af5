"""Facial feature points: Harris corners among the face's skin pixels, tracked by pyramidal LK.

Paper, section 4: the skin pixels inside the head box are marked, corners are selected there (Harris),
and they are tracked from frame to frame with a dissimilarity measure that discards features, for
example under occlusion. Here the dissimilarity is twofold: the forward-backward error of pyramidal
Lucas-Kanade (track forward, then back, and compare with the start) and the patch difference LK
reports (mean absolute grey difference of the matched windows). Corners are re-detected when fewer
than ``min_features`` survive.

To keep the cost independent of the face size, the tracker works on a grey crop around the head box
scaled so that the head box is about ``work_face_height_px`` tall (never enlarged). Point positions
and displacements are reported in full-resolution pixels.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np
import numpy.typing as npt

from tracking.blobs import Region
from tracking.box import Box
from tracking.exceptions import ConfigError

__all__ = ["FaceFeatureTracker", "FeatureConfig", "FeatureStep", "column_median"]


@dataclass(frozen=True)
class FeatureConfig:
    """Corner selection and LK tracking of facial features.

    Attributes:
        max_features: most corners kept.
        min_features: re-detect corners when fewer survive.
        use_harris: Harris corner response (paper) instead of Shi-Tomasi's minimum eigenvalue.
        harris_k: Harris detector free parameter.
        quality_level: corners weaker than this fraction of the best one are dropped.
        min_distance_px: smallest distance between corners [work px].
        block_size: corner neighbourhood [work px].
        work_face_height_px: the crop is scaled so the head box is this tall [work px].
        margin: crop margin around the head box, as a fraction of its size.
        lk_window_px: LK window side [work px].
        lk_levels: pyramid levels above the base image.
        max_fb_error_px: largest forward-backward error of a kept feature [work px].
        max_patch_error: largest LK patch difference of a kept feature [grey level, 0-255].
    """

    max_features: int = 32
    min_features: int = 12
    use_harris: bool = True
    harris_k: float = 0.04
    quality_level: float = 0.01
    min_distance_px: float = 4.0
    block_size: int = 5
    work_face_height_px: int = 100
    margin: float = 0.25
    lk_window_px: int = 9
    lk_levels: int = 1
    max_fb_error_px: float = 0.6
    max_patch_error: float = 14.0

    def __post_init__(self) -> None:
        if not 1 <= self.min_features <= self.max_features:
            raise ConfigError(
                f"features: need 1 <= min_features <= max_features, got min_features="
                f"{self.min_features}, max_features={self.max_features}"
            )
        positive = ("harris_k", "quality_level", "min_distance_px", "max_fb_error_px")
        for name in (*positive, "max_patch_error"):
            if not getattr(self, name) > 0:
                raise ConfigError(f"features.{name} must be > 0, got {getattr(self, name)}")
        if self.block_size < 3 or self.lk_window_px < 3:
            raise ConfigError(
                f"features.block_size and lk_window_px must be >= 3 [work px], got "
                f"{self.block_size} and {self.lk_window_px}"
            )
        if self.work_face_height_px < 16 or not 0 <= self.margin <= 2 or self.lk_levels < 0:
            raise ConfigError(
                "features: need work_face_height_px >= 16, 0 <= margin <= 2, lk_levels >= 0; got "
                f"{self.work_face_height_px}, {self.margin}, {self.lk_levels}"
            )


@dataclass(frozen=True)
class FeatureStep:
    """Feature motion between the previous frame and this one (full-resolution pixels).

    Attributes:
        previous_px: (n, 2) positions (x, y) in the previous frame of the features that survived [px].
        current_px: (n, 2) positions of the same features in this frame [px].
    """

    previous_px: npt.NDArray[np.float64]
    current_px: npt.NDArray[np.float64]

    @property
    def tracked(self) -> int:
        """Number of features followed from the previous frame."""
        return len(self.current_px)

    def median_displacement(self) -> tuple[float, float]:
        """Median (dx, dy) of the tracked features [px]; (0, 0) when none."""
        if self.tracked == 0:
            return (0.0, 0.0)
        d = column_median(self.current_px - self.previous_px)
        return (float(d[0]), float(d[1]))


_EMPTY = np.zeros((0, 2), np.float64)
_LK_CRITERIA = (cv2.TERM_CRITERIA_EPS | cv2.TERM_CRITERIA_COUNT, 15, 0.03)


def column_median(values: npt.NDArray[np.float64]) -> npt.NDArray[np.float64]:
    """Median of each column of a non-empty (n, k) array (``np.median`` without its overhead)."""
    n = len(values)
    k = n // 2
    if n % 2:
        return np.partition(values, k, axis=0)[k]
    part = np.partition(values, [k - 1, k], axis=0)
    return (part[k - 1] + part[k]) / 2.0


class FaceFeatureTracker:
    """Selects and follows corner features on the face from frame to frame.

    Args:
        config: detector and tracker settings.
    """

    def __init__(self, config: FeatureConfig | None = None) -> None:
        self.config = config or FeatureConfig()
        self.reset()

    def reset(self) -> None:
        """Forget all features and the previous crop."""
        self._crop: npt.NDArray[np.uint8] | None = None
        self._grey: npt.NDArray[np.uint8] | None = None
        self._grey_frame: object = None
        self._roi = Box(0, 0, 0, 0)
        self._scale = 1.0
        self._points = _EMPTY

    @property
    def points_px(self) -> npt.NDArray[np.float64]:
        """(n, 2) current feature positions (x, y) [px] (a copy)."""
        return self._points.copy()

    def track(self, frame_bgr: npt.NDArray[np.uint8]) -> FeatureStep:
        """Follow the features from the previous frame into this one.

        Args:
            frame_bgr: (H, W, 3) uint8 BGR frame.

        Returns:
            The surviving features before and now; they become the current features.
        """
        previous, current = _EMPTY, _EMPTY
        self._grey, self._grey_frame = None, None
        if self._crop is not None and len(self._points) > 0 and not self._roi.is_empty:
            grey = self._grey_crop(frame_bgr, self._roi, self._scale)
            previous, current = self._track(grey)
            self._grey, self._grey_frame = grey, frame_bgr
        self._points = current
        return FeatureStep(previous, current)

    def prepare(
        self,
        frame_bgr: npt.NDArray[np.uint8],
        head_box: Box,
        face: Region | None = None,
    ) -> int:
        """Keep this frame's crop around the head box for the next frame; re-detect if needed.

        Features that left the head box are dropped; corners are detected among the face's skin
        pixels when fewer than ``min_features`` remain. The crop of the previous call is kept while
        the head box stays well inside it, so that most frames convert only one crop.

        Args:
            frame_bgr: (H, W, 3) uint8 BGR frame (the same as given to :meth:`track`).
            head_box: the head box in this frame [px].
            face: the face's skin region; None allows corners anywhere in the head box.

        Returns:
            The number of features held for the next frame.
        """
        height, width = frame_bgr.shape[:2]
        c = self.config
        scale = min(1.0, c.work_face_height_px / max(head_box.height, 1))
        inner = head_box.expanded(0.4 * c.margin * head_box.width, 0.4 * c.margin * head_box.height)
        inner = inner.clipped(width, height)
        keep = (
            self._grey is not None
            and self._grey_frame is frame_bgr
            and not self._roi.is_empty
            and inner.intersection(self._roi) == inner
            and abs(scale / self._scale - 1.0) < 0.15
        )
        if keep:
            self._crop = self._grey
        else:
            roi = head_box.expanded(c.margin * head_box.width, c.margin * head_box.height)
            roi = roi.clipped(width, height)
            if roi.is_empty:
                self.reset()
                return 0
            self._roi, self._scale = roi, scale
            self._crop = self._grey_crop(frame_bgr, roi, scale)
        self._grey, self._grey_frame = None, None
        self._points = self._points[_inside(self._points, head_box)]
        if len(self._points) < c.min_features:
            self._detect(head_box, face)
        return len(self._points)

    def _grey_crop(self, frame: npt.NDArray[np.uint8], roi: Box, scale: float) -> npt.NDArray:
        step = max(1, int(1.0 / scale))
        view = frame[roi.y0 : roi.y1, roi.x0 : roi.x1]
        if step > 1:  # decimate before the colour conversion; faster than a strided view
            small = (max(roi.width // step, 1), max(roi.height // step, 1))
            view = np.asarray(cv2.resize(view, small, interpolation=cv2.INTER_NEAREST), np.uint8)
        grey = cv2.cvtColor(view, cv2.COLOR_BGR2GRAY)
        size = (max(int(round(roi.width * scale)), 1), max(int(round(roi.height * scale)), 1))
        if (grey.shape[1], grey.shape[0]) != size:
            grey = np.asarray(cv2.resize(grey, size, interpolation=cv2.INTER_AREA), np.uint8)
        return grey

    def _to_work(self, points: npt.NDArray[np.float64]) -> npt.NDArray[np.float32]:
        origin = np.array([self._roi.x0, self._roi.y0], np.float64)
        return ((points - origin + 0.5) * self._scale - 0.5).astype(np.float32).reshape(-1, 1, 2)

    def _to_full(self, work: npt.NDArray[np.float32]) -> npt.NDArray[np.float64]:
        origin = np.array([self._roi.x0, self._roi.y0], np.float64)
        return (work.reshape(-1, 2).astype(np.float64) + 0.5) / self._scale - 0.5 + origin

    def _track(self, grey: npt.NDArray[np.uint8]) -> tuple[npt.NDArray, npt.NDArray]:
        if self._crop is None or grey.shape != self._crop.shape:
            return _EMPTY, _EMPTY
        p0 = self._to_work(self._points)
        c = self.config
        win = (c.lk_window_px, c.lk_window_px)
        p1, st1, err = cv2.calcOpticalFlowPyrLK(
            self._crop, grey, p0, None, winSize=win, maxLevel=c.lk_levels, criteria=_LK_CRITERIA
        )
        back, st2, _ = cv2.calcOpticalFlowPyrLK(
            grey, self._crop, p1, None, winSize=win, maxLevel=c.lk_levels, criteria=_LK_CRITERIA
        )
        d = (back - p0).reshape(-1, 2)
        fb = np.sqrt((d * d).sum(axis=1))  # np.linalg.norm(d, axis=1), without its overhead
        h, w = grey.shape
        q = p1.reshape(-1, 2)
        good = (
            (st1.ravel() == 1)
            & (st2.ravel() == 1)
            & (fb <= self.config.max_fb_error_px)
            & (err.ravel() <= self.config.max_patch_error)
            & ((q >= 0) & (q <= (w - 1, h - 1))).all(axis=1)
        )
        return self._points[good], self._to_full(p1[good])

    def _work_mask(self, head_box: Box, face: Region | None) -> npt.NDArray[np.uint8]:
        """Where corners may be detected, in work-crop pixels."""
        s = self._scale
        shape = self._crop.shape if self._crop is not None else (0, 0)
        inner = head_box.intersection(self._roi)
        box_mask = np.zeros(shape, np.uint8)
        if inner.is_empty:
            return box_mask
        r0, r1 = int((inner.y0 - self._roi.y0) * s), int(np.ceil((inner.y1 - self._roi.y0) * s))
        c0, c1 = int((inner.x0 - self._roi.x0) * s), int(np.ceil((inner.x1 - self._roi.x0) * s))
        box_mask[r0:r1, c0:c1] = 255
        if face is None or face.is_empty:
            return box_mask
        k = face.stride * s
        size = (
            max(int(round(face.mask.shape[1] * k)), 1),
            max(int(round(face.mask.shape[0] * k)), 1),
        )
        scaled = cv2.resize(face.mask, size, interpolation=cv2.INTER_NEAREST)
        ox = int(round((face.roi.x0 - self._roi.x0) * s))
        oy = int(round((face.roi.y0 - self._roi.y0) * s))
        mask = np.zeros(shape, np.uint8)
        y0, x0 = max(oy, 0), max(ox, 0)
        y1, x1 = min(oy + scaled.shape[0], shape[0]), min(ox + scaled.shape[1], shape[1])
        if y1 > y0 and x1 > x0:
            mask[y0:y1, x0:x1] = scaled[y0 - oy : y1 - oy, x0 - ox : x1 - ox]
        side = max(3, int(round(0.08 * self.config.work_face_height_px)) | 1)
        grown = cv2.dilate(mask, np.ones((side, side), np.uint8))
        return np.asarray(cv2.bitwise_and(grown, box_mask), np.uint8)

    def _detect(self, head_box: Box, face: Region | None) -> None:
        crop = self._crop
        if crop is None:
            return
        c = self.config
        wanted = c.max_features - len(self._points)
        if wanted <= 0:
            return
        mask = self._work_mask(head_box, face)
        if len(self._points) > 0:
            for x, y in self._to_work(self._points).reshape(-1, 2):
                cv2.circle(mask, (int(x), int(y)), int(c.min_distance_px), 0, -1)
        corners = cv2.goodFeaturesToTrack(
            crop,
            maxCorners=wanted,
            qualityLevel=c.quality_level,
            minDistance=c.min_distance_px,
            mask=mask,
            blockSize=c.block_size,
            useHarrisDetector=c.use_harris,
            k=c.harris_k,
        )
        if corners is not None and len(corners) > 0:
            found = np.asarray(corners, np.float32)
            self._points = np.vstack((self._points, self._to_full(found)))


def _inside(points: npt.NDArray[np.float64], box: Box) -> npt.NDArray[np.bool_]:
    if len(points) == 0:
        return np.zeros(0, bool)
    return (
        (points[:, 0] >= box.x0)
        & (points[:, 0] < box.x1)
        & (points[:, 1] >= box.y0)
        & (points[:, 1] < box.y1)
    )
