"""Blob recognition on the sub-sampled mask, region growing in boxes, the far-end hand point."""

from __future__ import annotations

import numpy as np
import pytest

from tracking import Box, SkinConfig, grow_region, recognise_blobs, skin_mask
from tracking.blobs import Region, subsample_factor
from tracking.hand_point import hand_point
from tracking.initialisation import InitConfig, find_person
from tracking.scene2d import HeadSpec, LimbSpec, render_scene

CENTROID_TOL_PX = 0.5
COARSE_TOL_PX = 3.0  # a sub-sampled centroid at factor 4


def scene() -> np.ndarray:
    return render_scene(
        (640, 480),
        head=HeadSpec((320, 120)),
        right=LimbSpec((200, 330)),
        left=LimbSpec((450, 335)),
        noise=0.0,
    )


def test_subsample_factor() -> None:
    assert subsample_factor(640, 480, 160) == 4
    assert subsample_factor(320, 240, 160) == 2
    assert subsample_factor(100, 80, 160) == 1
    assert subsample_factor(4000, 3000, 160) == 25


def test_three_blobs_with_full_resolution_units() -> None:
    blob_map = recognise_blobs(scene(), SkinConfig(), factor=4, min_area_px=100)
    assert blob_map.mask.shape == (120, 160)
    assert len(blob_map.blobs) == 3
    head, *hands = blob_map.blobs  # largest first
    assert head.centroid == pytest.approx((320, 120), abs=COARSE_TOL_PX)
    assert head.box.width == pytest.approx(80, abs=8)
    assert head.area_px == pytest.approx(np.pi * 40 * 52, rel=0.1)
    assert sorted(round(h.centroid[0]) for h in hands) == pytest.approx([200, 450], abs=3)


def test_small_blobs_are_dropped() -> None:
    blob_map = recognise_blobs(scene(), SkinConfig(), factor=4, min_area_px=3000)
    assert len(blob_map.blobs) == 1


def test_three_blob_initialisation_assigns_sides() -> None:
    blob_map = recognise_blobs(scene(), SkinConfig(), factor=4, min_area_px=100)
    person = find_person(blob_map.blobs, 640 * 480, InitConfig())
    assert person is not None
    assert person.head.centroid[1] < 150
    assert person.right is not None and person.left is not None
    assert person.right.centroid[0] < person.left.centroid[0]  # person's right = image left


def test_hands_above_the_head_do_not_initialise() -> None:
    image = render_scene(
        (640, 480),
        head=HeadSpec((320, 330)),
        right=LimbSpec((200, 120)),
        left=LimbSpec((450, 120)),
        noise=0.0,
    )
    blob_map = recognise_blobs(image, SkinConfig(), factor=4, min_area_px=100)
    assert find_person(blob_map.blobs, 640 * 480, InitConfig()) is None


def test_region_growing_is_exact_at_full_resolution() -> None:
    image = scene()
    blob_map = recognise_blobs(image, SkinConfig(), factor=4, min_area_px=100)
    hand = min(blob_map.blobs, key=lambda b: b.centroid[0])
    region = grow_region(image, blob_map, [hand.label], hand.box.expanded(4), SkinConfig())
    assert region.stride == 1
    assert region.centroid == pytest.approx((200, 330), abs=CENTROID_TOL_PX)
    direct = (skin_mask(image[300:360, 170:230], SkinConfig()) > 0).sum()
    assert region.area_px == direct  # every skin pixel of the hand, nothing else
    assert region.box.as_tuple() == pytest.approx((182, 308, 219, 353), abs=1)


def test_region_excludes_boxes_and_other_blobs() -> None:
    image = scene()
    blob_map = recognise_blobs(image, SkinConfig(), factor=4, min_area_px=100)
    head = blob_map.blobs[0]
    everything = Box(0, 0, 640, 480)
    region = grow_region(image, blob_map, [head.label], everything, SkinConfig())
    assert region.centroid == pytest.approx((320, 120), abs=CENTROID_TOL_PX)  # no hand pixels
    cut = grow_region(image, blob_map, [head.label], everything, SkinConfig(), exclude=[Box(0, 0, 320, 480)])
    assert cut.box.x0 >= 320
    assert cut.area_px == pytest.approx(region.area_px / 2, rel=0.05)


def test_large_regions_are_strided_but_accurate() -> None:
    image = render_scene((1280, 960), head=HeadSpec((640, 480), axes=(200, 260)), noise=0.0)
    blob_map = recognise_blobs(image, SkinConfig(), factor=8, min_area_px=100)
    region = grow_region(image, blob_map, [1], Box(300, 150, 1000, 800), SkinConfig())
    assert region.stride > 1
    assert region.centroid == pytest.approx((640, 480), abs=region.stride)
    direct = (skin_mask(image, SkinConfig()) > 0).sum()
    assert region.area_px == pytest.approx(direct, rel=0.02)
    assert region.full_mask().shape == (region.roi.height, region.roi.width)


def test_far_end_of_a_bare_arm_and_centroid_of_a_hand() -> None:
    image = render_scene(
        (640, 480),
        right=LimbSpec((120, 330), elbow=(230, 330), shoulder=(255, 230)),
        left=LimbSpec((450, 330)),
        noise=0.0,
    )
    blob_map = recognise_blobs(image, SkinConfig(), factor=4, min_area_px=100)
    arm, hand = sorted(blob_map.blobs, key=lambda b: b.centroid[0])
    anchor = (240.0, 190.0)  # an estimated right shoulder
    region = grow_region(image, blob_map, [arm.label], arm.box.expanded(4), SkinConfig())
    part = hand_point(region, anchor, hand_length_px=50)
    assert part.point[0] == pytest.approx(120 + 5, abs=6)  # at the hand, a little towards the wrist
    assert part.point[1] == pytest.approx(330, abs=2)
    assert part.box.width <= 62  # the hand part, not the forearm
    assert part.root[0] > 200  # the body end is the elbow
    region = grow_region(image, blob_map, [hand.label], hand.box.expanded(4), SkinConfig())
    part = hand_point(region, (400.0, 190.0), hand_length_px=50)
    assert part.point == pytest.approx((450, 330), abs=CENTROID_TOL_PX)  # compact: plain centroid


def _seeded_skin_reference(
    image: np.ndarray, blob_map, labels: list[int], roi: Box, stride: int, exclude: list[Box]
) -> np.ndarray:
    """The definition of a grown region, pixel by pixel: skin at a sampled pixel whose cell or a
    neighbouring cell (the one-cell dilation) belongs to one of the blobs, outside ``exclude``."""
    f = blob_map.factor
    ys = np.arange(roi.y0, roi.y1, stride)
    xs = np.arange(roi.x0, roi.x1, stride)
    skin = skin_mask(
        np.ascontiguousarray(image[roi.y0 : roi.y1 : stride, roi.x0 : roi.x1 : stride]), SkinConfig()
    )
    chosen = np.pad(np.isin(blob_map.labels, labels), 1)
    h, w = blob_map.labels.shape
    seeded = np.zeros((h, w), bool)
    for dy in range(3):
        for dx in range(3):
            seeded |= chosen[dy : dy + h, dx : dx + w]
    keep = (skin > 0) & seeded[np.ix_(ys // f, xs // f)]
    for box in exclude:
        keep &= ~(((ys >= box.y0) & (ys < box.y1))[:, None] & ((xs >= box.x0) & (xs < box.x1))[None, :])
    return keep


@pytest.mark.parametrize("max_side_px", [160, 40])  # 40: every box is sampled with a stride
def test_grown_region_is_the_seeded_skin_test(max_side_px: int) -> None:
    image = render_scene(
        (640, 480),
        head=HeadSpec((320, 120)),
        right=LimbSpec((200, 330), elbow=(250, 380), shoulder=(270, 250)),
        left=LimbSpec((450, 335)),
        noise=6.0,
        seed=3,
    )
    blob_map = recognise_blobs(image, SkinConfig(), factor=4, min_area_px=100)
    head, arm, hand = (min(blob_map.blobs, key=lambda b: abs(b.centroid[0] - x)) for x in (320, 210, 450))
    cases = [
        ([head.label], Box(240, 40, 400, 200), []),
        ([head.label, hand.label], Box(100, 40, 600, 470), []),
        ([head.label, arm.label, hand.label], Box(-50, -30, 700, 520), [Box(280, 0, 360, 200)]),
        ([arm.label], Box(150, 250, 330, 460), [Box(0, 0, 640, 320), Box(0, 0, 190, 480)]),
    ]
    strides = []
    for labels, roi, exclude in cases:
        region = grow_region(
            image, blob_map, labels, roi, SkinConfig(), exclude=exclude, max_side_px=max_side_px
        )
        s = region.stride
        strides.append(s)
        keep = _seeded_skin_reference(image, blob_map, labels, region.roi, s, exclude)
        np.testing.assert_array_equal(region.mask > 0, keep)
        rows, cols = np.nonzero(keep)
        assert len(rows) > 0
        assert region.area_px == len(rows) * s * s
        assert region.centroid == pytest.approx(
            (region.roi.x0 + s * cols.mean(), region.roi.y0 + s * rows.mean()), abs=1e-9
        )
        assert region.box == Box(
            region.roi.x0 + s * cols.min(),
            region.roi.y0 + s * rows.min(),
            min(region.roi.x0 + s * (cols.max() + 1), region.roi.x1),
            min(region.roi.y0 + s * (rows.max() + 1), region.roi.y1),
        )
    assert min(strides) > 1 if max_side_px == 40 else min(strides) == 1 < max(strides)


def test_region_measures_match_its_pixels() -> None:
    rng = np.random.default_rng(7)
    for _ in range(200):
        h, w = (int(v) for v in rng.integers(1, 60, 2))
        mask = np.where(rng.random((h, w)) < rng.random() ** 2, 255, 0).astype(np.uint8)
        stride = int(rng.integers(1, 4))
        roi = Box(5, 9, 5 + w * stride, 9 + h * stride)
        wide = np.zeros((h, 2 * w), np.uint8)
        wide[:, ::2] = mask
        view = wide[:, ::2]  # a non-contiguous view of the same mask
        assert not view.flags.c_contiguous
        region = Region.from_mask(roi, view, stride)
        rows, cols = np.nonzero(mask)
        if len(rows) == 0:
            assert region.is_empty and region.box.is_empty
            continue
        assert region.area_px == len(rows) * stride**2
        assert region.centroid == pytest.approx(
            (5 + stride * cols.mean(), 9 + stride * rows.mean()), abs=1e-9
        )
        assert region.box == Box(
            5 + stride * cols.min(),
            9 + stride * rows.min(),
            5 + stride * (cols.max() + 1),
            9 + stride * (rows.max() + 1),
        )
        same = region.without([Box(0, 0, 3, 3)])  # a box off its pixels removes nothing
        assert (same.area_px, same.centroid, same.box) == (region.area_px, region.centroid, region.box)
        inside = mask[rows.min() : rows.max() + 1, cols.min() : cols.max() + 1]
        empty = np.argwhere(inside == 0)
        if len(empty):  # a box inside the region's box over an empty cell: the mask is cut, nothing changes
            r, c = (int(v) for v in empty[0] + (rows.min(), cols.min()))
            cell = Box(5 + stride * c, 9 + stride * r, 5 + stride * (c + 1), 9 + stride * (r + 1))
            cut = region.without([cell])
            assert (cut.area_px, cut.centroid, cut.box) == (region.area_px, region.centroid, region.box)
        r, c = int(rows[0]), int(cols[0])  # a box over a set cell: that cell goes, the rest stays
        cell = Box(5 + stride * c, 9 + stride * r, 5 + stride * (c + 1), 9 + stride * (r + 1))
        cleared = mask.copy()
        cleared[r, c] = 0
        expected = Region.from_mask(region.roi, cleared, stride)
        cut = region.without([cell])
        assert (cut.area_px, cut.centroid, cut.box) == (expected.area_px, expected.centroid, expected.box)
        assert cut.area_px == region.area_px - stride**2


def test_box_overlap_agrees_with_intersection() -> None:
    rng = np.random.default_rng(11)
    for _ in range(2000):
        a, b = (Box(*(int(v) for v in rng.integers(-5, 15, 4))) for _ in range(2))
        assert a.overlaps(b) == (not a.intersection(b).is_empty) == b.overlaps(a)
        assert a.shifted(np.float64(0.5), np.float64(-1.5)) == a.shifted(0.5, -1.5)  # numpy scalars too
        assert a.expanded(np.float64(2.5)) == a.expanded(2.5)
        for box in (a.shifted(np.float64(0.5), np.float64(-1.5)), a.expanded(np.float64(2.5))):
            assert all(type(v) is int for v in (box.x0, box.y0, box.x1, box.y1))  # not numpy scalars
