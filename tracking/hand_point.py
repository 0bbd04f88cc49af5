"""The hand point of a skin region: the hand's own centre, also when the blob is a whole bare arm.

A bare forearm (or a whole bare arm) and its hand make one skin blob; the hand point must be the
centre of gravity of the hand part, neither the blob's centroid (on the forearm) nor its tip (the
fingertips). The rule:

1. A region whose bounding box fits within one hand length is a hand alone: its centroid.
2. Otherwise it is an arm. Its two ends are found along the arm: ``e1`` is the pixel farthest from
   the centroid, ``e2`` the pixel farthest from ``e1`` (the two ends of the longest chord, which
   follows a straight or moderately bent limb).
3. The hand end. The arm's body end (the elbow where a sleeve starts, or the shoulder) moves much
   less than the hand, so while an arm is tracked its body end is the end nearer the previous body
   end; without one, the hand end is the end nearer the hand's predicted point; when neither choice
   is clear (or at the start), it is the end nearer the region's far end from the estimated
   shoulder, walking inside the region. So a forearm
   raised to the face, whose hand is nearer the shoulder than its elbow, keeps its hand end. At the
   start the hand is the region's far end from the shoulder along the region itself (a geodesic
   walk, :func:`geodesic_far_end`), so a bent bare arm gets its hand end too.
4. Near the hand end the arm's direction is the principal axis of the pixels within
   ``AXIS_REACH`` hand lengths of it. The hand is the slice of pixels within one hand length of the
   end along that axis, or up to the wrist where the width profile shows one (a palm seen flat is
   wider than the wrist), its far edge faded over ``SOFT_EDGE``; the hand point is its centroid.

The hand length [px] is an anthropometric guess from the head (a hand is about as long as the face
is high, about 1.45 head-box widths; :class:`tracking.targets.MotionConfig`). A hand seen end-on is
foreshortened, so its slice then reaches into the wrist; the error is a fraction of the difference.
When the hand end lies on the frame's border the hand is out of view: the point is then the
centroid of the arm's last ``CUT_SLICE`` hand lengths inside the frame, the visible part nearest it.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import cv2
import numpy as np
import numpy.typing as npt

from tracking.blobs import Region
from tracking.box import Box

__all__ = ["HandPart", "geodesic_far_end", "hand_end", "hand_point"]

MAX_POINTS = 700
"""A region is sampled on a grid of at most about this many points (its centroid to a fraction of
a pixel, the cost bounded for whole arms and large frames) [-]."""

AXIS_REACH = 1.5
"""Pixels within this many hand lengths of the hand end give the arm's local direction [-]."""

SOFT_EDGE = 0.2
"""The hand slice fades out over this many hand lengths around its end, so that its centroid does
not jump when the cut moves across a wide forearm [-]."""

WRIST_SEARCH = (0.75, 1.4)
"""A wrist is searched this many hand lengths from the tip (foreshortened to stretched) [-]."""

WRIST_END_MARGIN = 0.35
"""No wrist is searched this close (in hand lengths) to the region's body end, where a forearm
tapers to the elbow or the sleeve [-]."""

WRIST_WINDOW = 0.125
"""Widths are compared over this many hand lengths on either side of a candidate wrist [-]."""

WRIST_DROP = 0.1
"""A wrist is a drop of at least this fraction of the width from the hand to the forearm [-]."""

CUT_SLICE = 0.5
"""When the arm leaves the frame at its hand end, the hand point is the centroid of the arm's last
this many hand lengths inside the frame: the visible point nearest the hand [-]."""

CLEAR_ROOT = 0.25
"""The previous body end picks the body end when one end is nearer by this many hand lengths [-]."""

EXIT_LENGTH = 0.8
"""A region this many hand lengths long that touches the frame's border is treated as an arm (its
hand end may be out of view), however compact [-]."""

STALE_ROOT = 1.0
"""A previous body end farther than this many hand lengths from the region is not its end [-]."""

CLEAR_PREDICTION = 0.5
"""The predicted hand point picks the hand end when one end is nearer by this many hand lengths
(more than for the body end: after a foreshortened, compact blob the prediction is its centroid)."""


class HandPart(NamedTuple):
    """The hand part of a skin region.

    Attributes:
        point: centre of gravity of the hand part (x, y) [px].
        box: bounding box of the hand part [px].
        area_px: area of the hand part [px^2].
        root: the arm's body end (x, y) [px]; NaN for a hand alone.
        cut: True when the arm's hand end lies on the frame's border: the hand itself is (mostly)
            out of view, and ``point`` is the visible end of the arm.
    """

    point: tuple[float, float]
    box: Box
    area_px: float
    root: tuple[float, float] = (float("nan"), float("nan"))
    cut: bool = False


def _known(p: tuple[float, float]) -> bool:
    return math.isfinite(p[0]) and math.isfinite(p[1])


def _farthest(
    xs: npt.NDArray[np.float64], ys: npt.NDArray[np.float64], x: float, y: float
) -> tuple[int, npt.NDArray[np.float64]]:
    """Index of the point farthest from (x, y) and all squared distances [px^2]."""
    d = (xs - x) ** 2 + (ys - y) ** 2
    return int(d.argmax()), d


def _ends(
    xs: npt.NDArray[np.float64], ys: npt.NDArray[np.float64], centroid: tuple[float, float]
) -> tuple[int, int, npt.NDArray[np.float64]]:
    """The two ends of the longest chord (indices) and squared distances from the first [px^2]."""
    i1, _ = _farthest(xs, ys, *centroid)
    i2, d1 = _farthest(xs, ys, float(xs[i1]), float(ys[i1]))
    return i1, i2, d1


GEODESIC_CELLS = 48
"""The geodesic rule works on the region's mask pooled to at most this many cells on its longer side."""


def geodesic_far_end(region: Region, shoulder: tuple[float, float]) -> tuple[float, float]:
    """The region's point farthest from the shoulder along the region (through its own pixels) [px].

    An arm's skin is connected from its body end to the hand: walking inside the region from the
    pixel nearest the shoulder, the hand is the last pixel reached. A bent bare arm (upper arm down,
    forearm up to the chest, or raised to wave) has its hand nearer the shoulder in a straight line
    than its elbow, but not along the arm.

    Args:
        region: the skin region, not empty.
        shoulder: the estimated shoulder (x, y) [px].
    """
    mask = region.mask
    rows, cols = mask.shape
    k = max(1, -(-max(rows, cols) // GEODESIC_CELLS))
    pad_r, pad_c = (-rows) % k, (-cols) % k
    padded = np.pad(mask, ((0, pad_r), (0, pad_c))) if pad_r or pad_c else mask
    grid = padded.reshape(padded.shape[0] // k, k, padded.shape[1] // k, k).max(axis=(1, 3)) > 0
    ys, xs = np.nonzero(grid)
    if len(xs) == 0:
        return region.centroid
    cell = k * region.stride
    px = region.roi.x0 + (xs + 0.5) * cell
    py = region.roi.y0 + (ys + 0.5) * cell
    seed = int(np.argmin((px - shoulder[0]) ** 2 + (py - shoulder[1]) ** 2))
    inside = grid.astype(np.uint8)
    reached = np.zeros_like(inside)
    reached[ys[seed], xs[seed]] = 1
    steps = np.zeros(grid.shape, np.int32)
    kernel = np.ones((3, 3), np.uint8)
    for step in range(1, grid.size + 1):  # breadth-first: one 8-neighbour ring per step
        grown = cv2.dilate(reached, kernel) & inside
        new = grown > reached
        if not new.any():
            break
        steps[new] = step
        reached = grown
    far = steps[ys, xs]
    best = far.max()
    # among the farthest cells, the one farthest from the seed in a straight line
    pick = np.flatnonzero(far == best)
    d2 = (px[pick] - px[seed]) ** 2 + (py[pick] - py[seed]) ** 2
    i = int(pick[int(np.argmax(d2))])
    return (float(px[i]), float(py[i]))


def _hand_first(
    e1: tuple[float, float],
    e2: tuple[float, float],
    shoulder: tuple[float, float],
    hand_length_px: float,
    predicted: tuple[float, float] | None,
    root: tuple[float, float] | None,
    far_end: tuple[float, float] | None = None,
) -> bool:
    """True when ``e1`` is the hand end and ``e2`` the body end (rule 3 of the module).

    ``far_end``: the region's geodesic far end from the shoulder (:func:`geodesic_far_end`), which
    decides when neither the previous body end nor the prediction does; without it, the end
    farther from the shoulder in a straight line.
    """
    if root is not None and _known(root):
        d1, d2 = math.dist(e1, root), math.dist(e2, root)
        if abs(d1 - d2) >= CLEAR_ROOT * hand_length_px:
            return d1 > d2
    if predicted is not None and _known(predicted):
        d1, d2 = math.dist(e1, predicted), math.dist(e2, predicted)
        if abs(d1 - d2) >= CLEAR_PREDICTION * hand_length_px:
            return d1 < d2
    if far_end is not None:
        return math.dist(e1, far_end) <= math.dist(e2, far_end)
    return math.dist(e1, shoulder) >= math.dist(e2, shoulder)


def _decided(
    e1: tuple[float, float],
    e2: tuple[float, float],
    hand_length_px: float,
    predicted: tuple[float, float] | None,
    root: tuple[float, float] | None,
) -> bool:
    """True when the previous body end or the prediction picks the hand end (rule 3's first two)."""
    if root is not None and _known(root):
        if abs(math.dist(e1, root) - math.dist(e2, root)) >= CLEAR_ROOT * hand_length_px:
            return True
    if predicted is not None and _known(predicted):
        if abs(math.dist(e1, predicted) - math.dist(e2, predicted)) >= CLEAR_PREDICTION * hand_length_px:
            return True
    return False


def hand_end(
    points: npt.NDArray[np.float64],
    shoulder: tuple[float, float],
    hand_length_px: float,
    *,
    predicted: tuple[float, float] | None = None,
    root: tuple[float, float] | None = None,
) -> tuple[npt.NDArray[np.float64], npt.NDArray[np.float64]]:
    """The hand end and the other (body) end of an elongated point set.

    Args:
        points: (n, 2) pixel positions (x, y) of the region [px], n >= 1.
        shoulder: the estimated shoulder (x, y) [px].
        hand_length_px: length of a hand [px].
        predicted: the hand's predicted point (x, y) [px], or None when it is not being tracked.
        root: the arm's body end in the previous frame (x, y) [px], or None.

    Returns:
        (tip, root): the two ends (x, y) [px], the hand end first.
    """
    xs, ys = np.ascontiguousarray(points[:, 0]), np.ascontiguousarray(points[:, 1])
    mean = (float(xs.mean()), float(ys.mean()))
    i1, i2, _ = _ends(xs, ys, mean)
    e1, e2 = points[i1], points[i2]
    first = _hand_first((e1[0], e1[1]), (e2[0], e2[1]), shoulder, hand_length_px, predicted, root)
    return (e1, e2) if first else (e2, e1)


def _principal_axis(xs: npt.NDArray[np.float64], ys: npt.NDArray[np.float64]) -> tuple[float, float]:
    """Unit vector along the larger principal axis of a point set (closed form for 2 x 2)."""
    n = len(xs)
    dx, dy = xs - np.add.reduce(xs) / n, ys - np.add.reduce(ys) / n  # np.mean, without its overhead
    sxx, syy, sxy = float(dx @ dx), float(dy @ dy), float(dx @ dy)
    angle = 0.5 * math.atan2(2.0 * sxy, sxx - syy)
    return (math.cos(angle), math.sin(angle))


def _leaves_frame(box: Box, frame_size: tuple[int, int] | None, hand_length_px: float) -> bool:
    """True when a region at least ``EXIT_LENGTH`` hand lengths long runs into the frame's border.

    That is a forearm whose hand is out of view, not a hand alone.
    """
    if frame_size is None:
        return False
    width, height = frame_size
    long_side = max(box.width, box.height)
    touches = box.x0 <= 1 or box.y0 <= 1 or box.x1 >= width - 1 or box.y1 >= height - 1
    return touches and long_side >= EXIT_LENGTH * hand_length_px


def _on_border(p: tuple[float, float], frame_size: tuple[int, int], margin: float) -> bool:
    width, height = frame_size
    return bool(p[0] < margin or p[1] < margin or p[0] > width - 1 - margin or p[1] > height - 1 - margin)


def _wrist(along: npt.NDArray[np.float64], arm_end: float, hand_length_px: float) -> float:
    """Where the hand ends along the arm [px from the tip]: a wrist or the anthropometric length.

    The width profile of the slice (points per unit length) is searched within ``WRIST_SEARCH``
    hand lengths of the tip for the largest relative drop from the hand side to the forearm side
    (a palm seen flat is wider than the wrist); without a drop of at least ``WRIST_DROP`` the hand
    length is kept (a hand seen edge-on is narrower than its forearm: no step to find).

    Args:
        along: (n,) distances of the slice's points from the tip along the arm [px].
        arm_end: distance of the region's far (body) end from the tip [px].
        hand_length_px: the anthropometric hand length [px].
    """
    half = max(2, int(round(WRIST_WINDOW * hand_length_px)))
    lo = int(WRIST_SEARCH[0] * hand_length_px)
    hi = int(min(WRIST_SEARCH[1] * hand_length_px, arm_end - WRIST_END_MARGIN * hand_length_px))
    hi = min(hi, int(along.max()) - half)
    if hi <= lo:
        return hand_length_px
    counts = np.bincount(along.astype(np.int64), minlength=hi + half + 1)
    cumulative = np.empty(len(counts) + 1, np.int64)
    cumulative[0] = 0
    np.cumsum(counts, out=cumulative[1:])
    # cumulative[c] for the cuts c = lo .. hi - 1, and at c - half (clamped at 0) and c + half
    here = cumulative[lo:hi]
    if lo >= half:
        behind = cumulative[lo - half : hi - half]
    else:
        behind = cumulative[np.maximum(np.arange(lo, hi) - half, 0)]
    before = here - behind
    after = cumulative[lo + half : hi + half] - here
    drop = (before - after) / np.maximum(before, 1)
    best = int(drop.argmax())
    return float(lo + best) if drop[best] >= WRIST_DROP else hand_length_px


def hand_point(
    region: Region,
    shoulder: tuple[float, float],
    hand_length_px: float,
    *,
    predicted: tuple[float, float] | None = None,
    root: tuple[float, float] | None = None,
    frame_size: tuple[int, int] | None = None,
) -> HandPart:
    """The hand part of a hand's (or bare arm's) skin region.

    Args:
        region: the skin region, not empty.
        shoulder: the estimated shoulder (x, y) [px] of this hand's side.
        hand_length_px: length of a hand [px].
        predicted: where the hand is expected in this frame (x, y) [px], or None.
        root: the arm's body end in the previous frame (x, y) [px], or None.
        frame_size: (width, height) of the frame [px]; an arm whose hand end lies on the frame's
            border has its hand outside the view: its point is then the visible end's centroid.

    Returns:
        The :class:`HandPart`: its centroid, box and area.
    """
    box = region.box
    if box.width**2 + box.height**2 <= hand_length_px**2 and not _leaves_frame(
        box, frame_size, hand_length_px
    ):
        return HandPart(region.centroid, box, region.area_px)
    if root is not None and _known(root) and box.distance_to(*root) > STALE_ROOT * hand_length_px:
        root = None  # the arm's body end of an earlier region (another arm, or two merged): not this one
    xs, ys = region.coords(max_points=MAX_POINTS)
    n = len(xs)
    if n < 3:
        return HandPart(region.centroid, box, region.area_px)
    i1, i2, d1 = _ends(xs, ys, region.centroid)
    e1, e2 = (float(xs[i1]), float(ys[i1])), (float(xs[i2]), float(ys[i2]))
    far_end = None
    if not _decided(e1, e2, hand_length_px, predicted, root):
        far_end = geodesic_far_end(region, shoulder)
    if _hand_first(e1, e2, shoulder, hand_length_px, predicted, root, far_end):
        (tx, ty), body, d_tip = e1, e2, d1
    else:
        (tx, ty), body = e2, e1
        d_tip = (xs - tx) ** 2 + (ys - ty) ** 2
    near = d_tip <= (AXIS_REACH * hand_length_px) ** 2
    nx, ny = xs[near], ys[near]
    ax, ay = _principal_axis(nx, ny)
    if ax * (body[0] - tx) + ay * (body[1] - ty) < 0:
        ax, ay = -ax, -ay
    along = (nx - tx) * ax + (ny - ty) * ay
    start = float(along.min())
    along -= start
    step = max(1.0, math.sqrt(region.area_px / n))  # grid spacing of coords()
    cut = frame_size is not None and _on_border((tx, ty), frame_size, 2.0 + step)
    if cut:
        length = CUT_SLICE * hand_length_px
    else:
        arm_end = (body[0] - tx) * ax + (body[1] - ty) * ay - start
        length = _wrist(along, arm_end, hand_length_px)
    ramp = SOFT_EDGE * length
    weight = (length + ramp / 2.0 - along) * (1.0 / ramp)
    np.minimum(np.maximum(weight, 0.0, out=weight), 1.0, out=weight)  # np.clip, without its overhead
    inside = weight > 0
    count = int(np.count_nonzero(inside))
    if count == n:
        return HandPart(region.centroid, box, region.area_px)
    px, py, weight = nx[inside], ny[inside], weight[inside]
    total = float(weight.sum())
    x, y = float(weight @ px) / total, float(weight @ py) / total
    hand_box = Box(
        math.floor(px.min()), math.floor(py.min()), math.ceil(px.max() + step), math.ceil(py.max() + step)
    )
    return HandPart((x, y), hand_box, region.area_px * total / n, body, cut)
