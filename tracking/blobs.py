"""Blob recognition on the sub-sampled skin mask and region growing at full resolution.

Paper, section 3: "a blob recognition identifies the hands and the head in the sub-sampled image.
Based on this information, a region growing approach segments the complete skin-colour region".

Coordinates follow OpenCV: pixel ``(row i, column j)`` has its centre at ``x = j, y = i`` [px].

- :func:`recognise_blobs` sub-samples the frame by an integer factor ``f`` (cell ``(i, j)`` of the
  small image covers full-resolution pixels ``[j f, (j + 1) f) x [i f, (i + 1) f)`` and is sampled
  at pixel ``j f + f // 2``), segments skin there, cleans the mask and labels its connected components.
- :func:`grow_region` segments at full resolution, but only inside a box, and keeps the skin pixels
  that belong to chosen sub-sampled blobs (dilated by one cell): the blobs are the seeds, the
  full-resolution skin test decides the pixels. The test runs only over the bounding box of the
  seed cells, the only pixels it can keep.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import cv2
import numpy as np
import numpy.typing as npt

from tracking.box import EMPTY_BOX, Box
from tracking.skin import SkinClassifier, clean_mask

__all__ = [
    "Blob",
    "BlobMap",
    "Region",
    "grow_region",
    "recognise_blobs",
    "subsample",
    "subsample_factor",
]

_DILATE_3x3 = np.ones((3, 3), np.uint8)


def subsample_factor(width: int, height: int, long_side_px: int) -> int:
    """Integer factor that brings the longer image side down to about ``long_side_px`` [px]."""
    return max(1, int(round(max(width, height) / max(long_side_px, 1))))


@dataclass(frozen=True)
class Blob:
    """One connected skin component of the sub-sampled mask, in full-resolution units.

    Attributes:
        label: its label in :attr:`BlobMap.labels`.
        box: bounding box [px] (full resolution).
        area_px: area [px^2] (full resolution, i.e. small-image cells times ``factor**2``).
        centroid: centre of gravity (x, y) [px].
        fill: area divided by box area, in (0, 1].
    """

    label: int
    box: Box
    area_px: float
    centroid: tuple[float, float]
    fill: float

    @property
    def aspect(self) -> float:
        """Height over width of the bounding box."""
        return self.box.height / max(self.box.width, 1)


@dataclass(frozen=True)
class BlobMap:
    """The result of blob recognition on one frame (arrays are not to be modified).

    Attributes:
        factor: sub-sampling factor ``f``.
        frame_width: full-resolution width [px].
        frame_height: full-resolution height [px].
        mask: (h, w) uint8 cleaned skin mask of the small image, 255 = skin.
        labels: (h, w) int32 connected-component labels of ``mask``, 0 = background.
        blobs: the components of at least the minimum area, largest first.
        label_cells: (n_labels,) number of small-image cells of each label (index 0: background).
        small: (h, w, 3) uint8 sub-sampled BGR frame the mask was segmented from.
    """

    factor: int
    frame_width: int
    frame_height: int
    mask: npt.NDArray[np.uint8]
    labels: npt.NDArray[np.int32]
    blobs: tuple[Blob, ...]
    label_cells: npt.NDArray[np.int32]
    small: npt.NDArray[np.uint8] | None = None

    def label_counts(self, box: Box) -> npt.NDArray[np.int64]:
        """(n_labels,) number of small-image cells of each label that lie (partly) inside ``box``."""
        f = self.factor
        h, w = self.labels.shape
        x0, y0 = min(max(box.x0 // f, 0), w), min(max(box.y0 // f, 0), h)
        x1, y1 = min(max(-(-box.x1 // f), 0), w), min(max(-(-box.y1 // f), 0), h)
        cells = self.labels[y0:y1, x0:x1]
        return np.bincount(cells.ravel(), minlength=len(self.label_cells))

    def seed_mask(self, labels: Sequence[int], roi: Box, stride: int = 1) -> npt.NDArray[np.uint8]:
        """Mask over ``roi`` of the cells of the given blobs, dilated by one cell.

        Args:
            labels: blob labels to include.
            roi: region, inside the frame [px].
            stride: the mask samples every ``stride``-th full-resolution row and column of ``roi``.

        Returns:
            (ceil(roi.height / stride), ceil(roi.width / stride)) uint8 mask, 255 inside the blobs.
        """
        f = self.factor
        sx0, sy0 = max(roi.x0 // f - 1, 0), max(roi.y0 // f - 1, 0)
        sx1 = min(-(-roi.x1 // f) + 1, self.labels.shape[1])
        sy1 = min(-(-roi.y1 // f) + 1, self.labels.shape[0])
        sel = cv2.dilate(self._select(self.labels[sy0:sy1, sx0:sx1], labels), _DILATE_3x3)
        if stride == 1:
            big = cv2.resize(sel, (sel.shape[1] * f, sel.shape[0] * f), interpolation=cv2.INTER_NEAREST)
            ox, oy = roi.x0 - sx0 * f, roi.y0 - sy0 * f
            part = big[oy : oy + roi.height, ox : ox + roi.width]
            if part.shape == (roi.height, roi.width):
                return np.ascontiguousarray(part)
            out = np.zeros((roi.height, roi.width), np.uint8)
            out[: part.shape[0], : part.shape[1]] = part
            return out
        rows = _clamp(np.arange(roi.y0, roi.y1, stride) // f - sy0, sel.shape[0] - 1)
        cols = _clamp(np.arange(roi.x0, roi.x1, stride) // f - sx0, sel.shape[1] - 1)
        return np.asarray(sel.take(rows, axis=0).take(cols, axis=1), np.uint8)

    def _select(self, cells: npt.NDArray[np.int32], labels: Sequence[int]) -> npt.NDArray[np.uint8]:
        """255 where ``cells`` holds one of ``labels``, else 0 (one pass, no 0/1 to 0/255 step)."""
        if len(labels) == 1:
            return np.multiply(cells == labels[0], 255, dtype=np.uint8)
        lut = np.zeros(len(self.label_cells), np.uint8)
        lut[[label for label in labels if 0 <= label < len(lut)]] = 255
        return lut.take(cells)


def subsample(frame_bgr: npt.NDArray[np.uint8], factor: int) -> npt.NDArray[np.uint8]:
    """The sub-sampled frame: cell ``(i, j)`` is pixel ``(i f + f // 2, j f + f // 2)``."""
    if factor <= 1:
        return frame_bgr
    height, width = frame_bgr.shape[:2]
    sw, sh = max(width // factor, 1), max(height // factor, 1)
    return np.asarray(cv2.resize(frame_bgr, (sw, sh), interpolation=cv2.INTER_NEAREST_EXACT), np.uint8)


def recognise_blobs(
    frame_bgr: npt.NDArray[np.uint8],
    config: SkinClassifier,
    *,
    factor: int,
    min_area_px: float,
    small: npt.NDArray[np.uint8] | None = None,
    mask: npt.NDArray[np.uint8] | None = None,
) -> BlobMap:
    """Find the skin blobs of a frame on its sub-sampled image.

    Args:
        frame_bgr: (H, W, 3) uint8 BGR frame.
        config: the skin classifier (fixed thresholds or a learned model) and its morphology.
        factor: sub-sampling factor ``f`` >= 1.
        min_area_px: smallest blob kept [px^2] (full resolution).
        small: the frame already sub-sampled by ``factor`` (:func:`subsample`), if at hand.
        mask: the small image's skin mask (255 = skin) when the caller decided it, else
            ``config.mask(small)``.

    Returns:
        The :class:`BlobMap`, blobs sorted largest first.
    """
    height, width = frame_bgr.shape[:2]
    if small is None:
        small = subsample(frame_bgr, factor)
    mask = clean_mask(config.mask(small) if mask is None else mask, config)
    count, raw_labels, stats, centroids = cv2.connectedComponentsWithStatsWithAlgorithm(
        mask, connectivity=8, ltype=cv2.CV_32S, ccltype=cv2.CCL_GRANA
    )
    cell = float(factor * factor)
    half = float(factor // 2)  # INTER_NEAREST_EXACT samples pixel j * f + f // 2
    keep = np.nonzero(stats[1:, cv2.CC_STAT_AREA] * cell >= min_area_px)[0] + 1
    blobs = []
    for label in keep.tolist():
        x, y, w, h, area = stats[label].tolist()
        cx, cy = centroids[label].tolist()
        blobs.append(
            Blob(
                label=label,
                box=Box(x * factor, y * factor, (x + w) * factor, (y + h) * factor),
                area_px=area * cell,
                centroid=(cx * factor + half, cy * factor + half),
                fill=area / float(w * h),
            )
        )
    blobs.sort(key=lambda b: -b.area_px)
    cells = np.ascontiguousarray(stats[:, cv2.CC_STAT_AREA], dtype=np.int32)
    labels = np.asarray(raw_labels, np.int32)
    return BlobMap(factor, width, height, mask, labels, tuple(blobs), cells, small)


@dataclass(frozen=True)
class Region:
    """Skin pixels of one target grown at full resolution inside a box.

    Large boxes are sampled every ``stride``-th row and column, so that the cost stays bounded for
    close-up faces and huge frames; ``mask`` cell ``(i, j)`` is the full-resolution pixel
    ``(roi.x0 + j * stride, roi.y0 + i * stride)``.

    Attributes:
        roi: the box that was searched [px].
        mask: (ceil(roi.height / stride), ceil(roi.width / stride)) uint8 mask, 255 = pixel of this
            region (not to be modified).
        stride: sampling step of ``mask`` [px].
        area_px: area [px^2] (full resolution).
        centroid: mean pixel position (x, y) [px]; NaN when empty.
        box: bounding box of the pixels [px]; ``EMPTY_BOX`` when empty.
    """

    roi: Box
    mask: npt.NDArray[np.uint8]
    stride: int
    area_px: float
    centroid: tuple[float, float]
    box: Box

    @classmethod
    def from_mask(cls, roi: Box, mask: npt.NDArray[np.uint8], stride: int = 1) -> Region:
        """Measure a mask sampled over ``roi`` every ``stride`` px."""
        if mask.size == 0:
            return cls(roi, mask, stride, 0.0, _NAN2, EMPTY_BOX)
        cols = cv2.reduce(mask, 0, cv2.REDUCE_SUM, dtype=cv2.CV_32S).ravel()
        total = int(cols.sum())
        if total <= 0:
            return cls(roi, mask, stride, 0.0, _NAN2, EMPTY_BOX)
        rows = cv2.reduce(mask, 1, cv2.REDUCE_SUM, dtype=cv2.CV_32S).ravel()
        cx = float(cols @ np.arange(len(cols))) / total * stride + roi.x0
        cy = float(rows @ np.arange(len(rows))) / total * stride + roi.y0
        used_cols, used_rows = cols.nonzero()[0], rows.nonzero()[0]
        box = Box(
            roi.x0 + int(used_cols[0]) * stride,
            roi.y0 + int(used_rows[0]) * stride,
            min(roi.x0 + (int(used_cols[-1]) + 1) * stride, roi.x1),
            min(roi.y0 + (int(used_rows[-1]) + 1) * stride, roi.y1),
        )
        count = total / 255.0
        return cls(roi, mask, stride, count * stride * stride, (cx, cy), box)

    @property
    def is_empty(self) -> bool:
        """True when no pixel was found."""
        return self.area_px <= 0

    def _cells(self, box: Box) -> tuple[slice, slice]:
        return _cells_in(self.roi, self.stride, box)

    def within(self, box: Box) -> Region:
        """The part of the region inside ``box``."""
        if self.is_empty or self.box.intersection(box) == self.box:
            return self
        rows, cols = self._cells(box)
        mask = np.zeros_like(self.mask)
        mask[rows, cols] = self.mask[rows, cols]
        return Region.from_mask(self.roi, mask, self.stride)

    def without(self, boxes: Sequence[Box]) -> Region:
        """The part of the region outside all ``boxes``."""
        boxes = [box for box in boxes if box.overlaps(self.box)]
        if not boxes:
            return self
        mask = self.mask.copy()
        _clear_boxes(mask, self.roi, self.stride, boxes)
        return Region.from_mask(self.roi, mask, self.stride)

    def split(self, origin: npt.ArrayLike, normal: npt.ArrayLike) -> tuple[Region, Region]:
        """The region's pixels on either side of a line: ``(p - origin) . normal <= 0`` and ``> 0``.

        Args:
            origin: a point (x, y) on the line [px].
            normal: the line's normal (x, y); its side is the second part.
        """
        ox, oy = (float(v) for v in np.asarray(origin, np.float64))
        nx, ny = (float(v) for v in np.asarray(normal, np.float64))
        rows, cols = self.mask.shape
        xs = self.roi.x0 + np.arange(cols) * self.stride - ox
        ys = self.roi.y0 + np.arange(rows) * self.stride - oy
        beyond = (ys[:, None] * ny + xs[None, :] * nx) > 0
        second = np.where(beyond, self.mask, 0).astype(np.uint8)
        first = np.where(beyond, 0, self.mask).astype(np.uint8)
        return (
            Region.from_mask(self.roi, first, self.stride),
            Region.from_mask(self.roi, second, self.stride),
        )

    def full_mask(self) -> npt.NDArray[np.uint8]:
        """(roi.height, roi.width) uint8 mask at full resolution (nearest-neighbour upsampled)."""
        if self.stride == 1:
            return self.mask
        big = np.repeat(np.repeat(self.mask, self.stride, axis=0), self.stride, axis=1)
        return np.ascontiguousarray(big[: self.roi.height, : self.roi.width])

    def coords(self, max_points: int = 1500) -> tuple[npt.NDArray[np.float64], npt.NDArray[np.float64]]:
        """Pixel centres (x, y) [px] of the region on a regular grid of at most ~max_points.

        The mask is sampled again at the middle cell of every ``k`` x ``k`` block (``k`` chosen
        from the area), which keeps the cost bounded for large regions (whole arms, huge frames) at
        a sub-pixel cost in accuracy and without a shift of the centroid.

        Returns:
            (xs, ys): two (n,) arrays [px].
        """
        cells = self.area_px / (self.stride * self.stride)
        k = max(1, int(math.sqrt(cells / max(max_points, 1))))
        off = k // 2
        grid = np.ascontiguousarray(self.mask[off::k, off::k])
        found = cv2.findNonZero(grid) if grid.size else None  # (x, y), in np.nonzero's order
        xy = np.zeros((0, 2), np.int32) if found is None else found.reshape(-1, 2)
        s = k * self.stride
        o = off * self.stride
        x = xy[:, 0].astype(np.float64) * s + (self.roi.x0 + o)
        y = xy[:, 1].astype(np.float64) * s + (self.roi.y0 + o)
        return x, y

    def points(self, max_points: int = 1500) -> npt.NDArray[np.float64]:
        """(n, 2) pixel centres (x, y) [px] of the region on a regular grid (see :meth:`coords`)."""
        xs, ys = self.coords(max_points)
        return np.column_stack((xs, ys))


def grow_region(
    frame_bgr: npt.NDArray[np.uint8],
    blob_map: BlobMap,
    labels: Sequence[int],
    roi: Box,
    config: SkinClassifier,
    *,
    exclude: Sequence[Box] = (),
    max_side_px: int = 160,
) -> Region:
    """Full-resolution skin pixels inside ``roi`` that belong to the given sub-sampled blobs.

    Args:
        frame_bgr: (H, W, 3) uint8 BGR frame.
        blob_map: the frame's blob recognition result.
        labels: labels of the seed blobs.
        roi: search box [px]; clipped to the frame.
        config: the skin classifier.
        exclude: boxes whose pixels are left out (the paper's rule for a hand touching the face:
            only the part of the hand box outside the head box counts).
        max_side_px: boxes whose shorter side is longer than this are sampled with a stride so
            that it becomes about this long [px].

    Returns:
        The :class:`Region` (empty when nothing was found).
    """
    roi = roi.clipped(blob_map.frame_width, blob_map.frame_height)
    if roi.is_empty or not labels:
        return Region(roi, np.zeros((0, 0), np.uint8), 1, 0.0, _NAN2, EMPTY_BOX)
    stride = max(1, -(-min(roi.width, roi.height) // max(max_side_px, 1)))
    if stride > 1:  # whole cells of stride x stride pixels
        roi = Box(
            roi.x0, roi.y0, roi.x0 + roi.width // stride * stride, roi.y0 + roi.height // stride * stride
        )
    mask = blob_map.seed_mask(labels, roi, stride)
    _clear_boxes(mask, roi, stride, exclude)
    # Only pixels under the (remaining) seed can be kept: segment just their bounding box.
    x, y, w, h = cv2.boundingRect(mask)
    if w > 0 and h > 0:
        x0, y0 = roi.x0 + x * stride, roi.y0 + y * stride
        view = frame_bgr[y0 : y0 + h * stride, x0 : x0 + w * stride]
        if stride > 1:  # every stride-th pixel (an integer-ratio resize samples exactly those)
            view = np.asarray(cv2.resize(view, (w, h), interpolation=cv2.INTER_NEAREST), np.uint8)
        seed = mask[y : y + h, x : x + w]
        cv2.bitwise_and(seed, config.mask(view), dst=seed)
    return Region.from_mask(roi, mask, stride)


def _clear_boxes(mask: npt.NDArray[np.uint8], roi: Box, stride: int, boxes: Sequence[Box]) -> None:
    """Zero the cells of a mask sampled over ``roi`` every ``stride`` px that lie in ``boxes``."""
    for box in boxes:
        rows, cols = _cells_in(roi, stride, box)
        mask[rows, cols] = 0


def _cells_in(roi: Box, stride: int, box: Box) -> tuple[slice, slice]:
    """Rows and columns of a mask sampled over ``roi`` every ``stride`` px whose pixels lie in ``box``."""
    s = stride
    cut = box.intersection(roi)
    if cut.is_empty:
        return slice(0, 0), slice(0, 0)
    rows = slice(-(-(cut.y0 - roi.y0) // s), -(-(cut.y1 - roi.y0) // s))
    cols = slice(-(-(cut.x0 - roi.x0) // s), -(-(cut.x1 - roi.x0) // s))
    return rows, cols


_NAN2 = (float("nan"), float("nan"))


def _clamp(values: npt.NDArray[np.int64], high: int) -> npt.NDArray[np.int64]:
    """``np.clip(values, 0, high)`` without ``np.clip``'s per-call overhead."""
    return np.minimum(np.maximum(values, 0), high)
