"""Blob recognition on the sub-sampled skin mask and region growing at full resolution.

Paper, section 3: "a blob recognition identifies the hands and the head in the sub-sampled image.
Based on this information, a region growing approach segments the complete skin-colour region".

- :func:`recognise_blobs` sub-samples the frame by an integer factor ``f`` (cell ``(i, j)`` of the
  small image covers full-resolution pixels ``[j f, (j + 1) f) x [i f, (i + 1) f)`` and is sampled
  at its centre), segments skin there, cleans the mask and labels its connected components.
- :func:`grow_region` segments at full resolution, but only inside a box, and keeps the skin pixels
  that belong to chosen sub-sampled blobs (dilated by one cell): the blobs are the seeds, the
  full-resolution skin test decides the pixels.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import cv2
import numpy as np
import numpy.typing as npt

from tracking.box import EMPTY_BOX, Box
from tracking.skin import SkinConfig, clean_mask, skin_mask

__all__ = ["Blob", "BlobMap", "Region", "grow_region", "recognise_blobs", "subsample_factor"]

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
    """

    factor: int
    frame_width: int
    frame_height: int
    mask: npt.NDArray[np.uint8]
    labels: npt.NDArray[np.int32]
    blobs: tuple[Blob, ...]

    def seed_mask(self, labels: Sequence[int], roi: Box) -> npt.NDArray[np.uint8]:
        """Full-resolution mask over ``roi`` of the cells of the given blobs, dilated by one cell.

        Args:
            labels: blob labels to include.
            roi: region, inside the frame [px].

        Returns:
            (roi.height, roi.width) uint8 mask, 255 inside the (dilated) blobs.
        """
        f = self.factor
        sx0, sy0 = max(roi.x0 // f - 1, 0), max(roi.y0 // f - 1, 0)
        sx1 = min(-(-roi.x1 // f) + 1, self.labels.shape[1])
        sy1 = min(-(-roi.y1 // f) + 1, self.labels.shape[0])
        cells = self.labels[sy0:sy1, sx0:sx1]
        if len(labels) == 1:
            sel = (cells == labels[0]).astype(np.uint8)
        else:
            sel = np.isin(cells, np.asarray(labels)).astype(np.uint8)
        sel = cv2.dilate(sel, _DILATE_3x3)
        big = cv2.resize(
            sel, (sel.shape[1] * f, sel.shape[0] * f), interpolation=cv2.INTER_NEAREST
        )
        ox, oy = roi.x0 - sx0 * f, roi.y0 - sy0 * f
        out = np.zeros((roi.height, roi.width), np.uint8)
        part = big[oy : oy + roi.height, ox : ox + roi.width]
        out[: part.shape[0], : part.shape[1]] = part * np.uint8(255)
        return out


def recognise_blobs(
    frame_bgr: npt.NDArray[np.uint8],
    config: SkinConfig,
    *,
    factor: int,
    min_area_px: float,
) -> BlobMap:
    """Find the skin blobs of a frame on its sub-sampled image.

    Args:
        frame_bgr: (H, W, 3) uint8 BGR frame.
        config: skin thresholds and morphology.
        factor: sub-sampling factor ``f`` >= 1.
        min_area_px: smallest blob kept [px^2] (full resolution).

    Returns:
        The :class:`BlobMap`, blobs sorted largest first.
    """
    height, width = frame_bgr.shape[:2]
    sw, sh = max(width // factor, 1), max(height // factor, 1)
    if factor > 1:
        small = cv2.resize(frame_bgr, (sw, sh), interpolation=cv2.INTER_NEAREST_EXACT)
    else:
        small = frame_bgr
    mask = clean_mask(skin_mask(small, config), config)
    count, labels, stats, centroids = cv2.connectedComponentsWithStats(mask, connectivity=8)
    cell = float(factor * factor)
    blobs = []
    for label in range(1, count):
        x, y, w, h, area = (int(v) for v in stats[label])
        if area * cell < min_area_px:
            continue
        cx, cy = centroids[label]
        blobs.append(
            Blob(
                label=label,
                box=Box(x * factor, y * factor, (x + w) * factor, (y + h) * factor),
                area_px=area * cell,
                centroid=((cx + 0.5) * factor, (cy + 0.5) * factor),
                fill=area / float(w * h),
            )
        )
    blobs.sort(key=lambda b: -b.area_px)
    return BlobMap(factor, width, height, mask, labels, tuple(blobs))


@dataclass(frozen=True)
class Region:
    """Skin pixels of one target grown at full resolution inside a box.

    Attributes:
        roi: the box that was searched [px].
        mask: (roi.height, roi.width) uint8 mask, 255 = pixel of this region (not to be modified).
        area_px: number of pixels [px^2].
        centroid: mean pixel position (x, y) [px]; NaN when empty.
        box: tight bounding box of the pixels [px]; ``EMPTY_BOX`` when empty.
    """

    roi: Box
    mask: npt.NDArray[np.uint8]
    area_px: float
    centroid: tuple[float, float]
    box: Box

    @property
    def is_empty(self) -> bool:
        """True when no pixel was found."""
        return self.area_px <= 0

    def points(self, max_points: int = 1500) -> npt.NDArray[np.float64]:
        """(n, 2) pixel centres (x, y) [px] of the region on a regular grid of at most ~max_points.

        The mask is sampled every ``s``-th row and column (``s`` chosen from the area), which keeps
        the cost bounded for large regions (whole arms, huge frames) at a sub-pixel cost in accuracy.
        """
        stride = max(1, int(np.sqrt(self.area_px / max(max_points, 1))))
        ys, xs = np.nonzero(self.mask[::stride, ::stride])
        off = (stride - 1) / 2.0 + 0.5
        return np.column_stack(
            (xs * stride + self.roi.x0 + off, ys * stride + self.roi.y0 + off)
        ).astype(np.float64)


def grow_region(
    frame_bgr: npt.NDArray[np.uint8],
    blob_map: BlobMap,
    labels: Sequence[int],
    roi: Box,
    config: SkinConfig,
    *,
    exclude: Sequence[Box] = (),
) -> Region:
    """Full-resolution skin pixels inside ``roi`` that belong to the given sub-sampled blobs.

    Args:
        frame_bgr: (H, W, 3) uint8 BGR frame.
        blob_map: the frame's blob recognition result.
        labels: labels of the seed blobs.
        roi: search box [px]; clipped to the frame.
        config: skin thresholds.
        exclude: boxes whose pixels are left out (the paper's rule for a hand touching the face:
            only the part of the hand box outside the head box counts).

    Returns:
        The :class:`Region` (empty when nothing was found).
    """
    roi = roi.clipped(blob_map.frame_width, blob_map.frame_height)
    if roi.is_empty or not labels:
        return Region(roi, np.zeros((roi.height, roi.width), np.uint8), 0.0, _NAN2, EMPTY_BOX)
    view = frame_bgr[roi.y0 : roi.y1, roi.x0 : roi.x1]
    mask = skin_mask(view, config)
    cv2.bitwise_and(mask, blob_map.seed_mask(labels, roi), dst=mask)
    for box in exclude:
        cut = box.intersection(roi)
        if not cut.is_empty:
            mask[cut.y0 - roi.y0 : cut.y1 - roi.y0, cut.x0 - roi.x0 : cut.x1 - roi.x0] = 0
    moments = cv2.moments(mask, binaryImage=True)
    area = float(moments["m00"])
    if area <= 0:
        return Region(roi, mask, 0.0, _NAN2, EMPTY_BOX)
    cx = moments["m10"] / area + roi.x0 + 0.5
    cy = moments["m01"] / area + roi.y0 + 0.5
    x, y, w, h = cv2.boundingRect(mask)
    tight = Box(roi.x0 + x, roi.y0 + y, roi.x0 + x + w, roi.y0 + y + h)
    return Region(roi, mask, area, (float(cx), float(cy)), tight)


_NAN2 = (float("nan"), float("nan"))
