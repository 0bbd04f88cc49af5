"""Blob recognition on the sub-sampled mask, region growing in boxes, the far-end hand point."""

from __future__ import annotations

import numpy as np
import pytest

from tracking import Box, SkinConfig, grow_region, recognise_blobs, skin_mask
from tracking.blobs import subsample_factor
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
