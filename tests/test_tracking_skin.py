"""Skin-colour thresholds: the config is validated, the cloud separates skin from backgrounds."""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np
import pytest

from tracking import ConfigError, SkinConfig, skin_mask
from tracking.scene2d import CLOTH_BGR, SKIN_BGR, SKIN_DARK_BGR
from tracking.skin import clean_mask

MIN_SKIN_FRACTION = 0.6  # of the pixels of a hand-picked skin patch
MAX_BACKGROUND_FRACTION = 0.05  # of the pixels of a hand-picked background patch


def patch(bgr: tuple[int, int, int], size: int = 8) -> np.ndarray:
    return np.full((size, size, 3), bgr, np.uint8)


@pytest.mark.parametrize(
    "bgr",
    [SKIN_BGR, SKIN_DARK_BGR, (110, 140, 190), (70, 95, 150), (150, 170, 210)],
)
def test_skin_tones_are_skin(bgr: tuple[int, int, int]) -> None:
    assert skin_mask(patch(bgr), SkinConfig()).all()


@pytest.mark.parametrize(
    "bgr",
    [
        CLOTH_BGR,
        (255, 255, 255),  # white wall
        (128, 128, 128),  # grey
        (60, 40, 150),  # studio red
        (40, 50, 60),  # dark brown wood
        (200, 120, 60),  # sky blue
        (0, 0, 0),
    ],
)
def test_backgrounds_are_not_skin(bgr: tuple[int, int, int]) -> None:
    assert not skin_mask(patch(bgr), SkinConfig()).any()


def test_dark_rule_rejects_dim_warm_pixels() -> None:
    ycrcb = np.array([[[65, 134, 124]]], np.uint8)  # dim brown: Y 65, Cr 134
    bgr = cv2.cvtColor(ycrcb, cv2.COLOR_YCrCb2BGR)
    assert not skin_mask(bgr, SkinConfig()).any()
    assert skin_mask(bgr, SkinConfig(dark_cr_min=133)).all()  # the plain rectangle keeps it


def test_mask_is_uint8_0_255_and_works_on_views() -> None:
    image = np.zeros((20, 30, 3), np.uint8)
    image[5:10, 5:10] = SKIN_BGR
    mask = skin_mask(image[2:, 3:], SkinConfig())
    assert mask.dtype == np.uint8 and mask.shape == (18, 27)
    assert set(np.unique(mask)) == {0, 255}
    assert mask.sum() == 25 * 255


def test_clean_mask_removes_specks_and_fills_holes() -> None:
    mask = np.zeros((40, 40), np.uint8)
    mask[10:30, 10:30] = 255
    mask[20, 20] = 0  # a hole
    mask[2, 2] = 255  # a speck
    out = clean_mask(mask, SkinConfig())
    assert out[20, 20] == 255 and out[2, 2] == 0
    assert mask[2, 2] == 255  # input untouched


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"cr_min": 170}, r"cr_min \(170\) must not exceed skin.cr_max \(160\)"),
        ({"y_min": -1}, r"skin.y_min must be in \[0, 255\], got -1"),
        ({"cb_max": 300}, r"skin.cb_max must be in \[0, 255\], got 300"),
        ({"cr_min": 133.5}, "skin.cr_min must be an integer"),
        ({"dark_cr_min": 120}, r"dark_cr_min \(120\) must be >= skin.cr_min"),
    ],
)
def test_invalid_config(kwargs: dict, message: str) -> None:
    with pytest.raises(ConfigError, match=message):
        SkinConfig(**kwargs)


def test_config_is_frozen() -> None:
    config = SkinConfig()
    with pytest.raises(AttributeError):
        config.cr_min = 1  # type: ignore[misc]


@pytest.mark.shared
def test_shared_clips_skin_and_background_patches(shared_data: Path) -> None:
    """Hand-picked patches of the shared clips: (clip, frame, x0, y0, x1, y1, is_skin)."""
    patches = [
        ("comprendpas.mpg", 0, 370, 150, 395, 190, True),  # light face
        ("comprendpas.mpg", 0, 275, 380, 300, 430, True),  # bare forearm
        ("comprendpas.mpg", 0, 100, 200, 200, 400, False),  # white wall
        ("head_nodding.mp4", 0, 300, 130, 340, 170, True),  # dark face
        ("head_nodding.mp4", 0, 20, 150, 120, 300, False),  # grey background
        ("head_stationary.mp4", 0, 320, 120, 360, 160, True),  # dark face
        ("head_stationary.mp4", 0, 20, 100, 120, 250, False),  # red background
        ("WolfgangLanger_Pexels.mp4", 0, 420, 200, 460, 240, True),  # graded face
        ("WolfgangLanger_Pexels.mp4", 0, 0, 0, 120, 360, False),  # dark wood
        ("SOUP.mp4", 0, 150, 50, 170, 80, True),  # signer's face
        ("SOUP.mp4", 0, 0, 0, 60, 240, False),  # grey-blue background
    ]
    frames: dict[str, np.ndarray] = {}
    for name, index, x0, y0, x1, y1, is_skin in patches:
        key = f"{name}:{index}"
        if key not in frames:
            cap = cv2.VideoCapture(str(shared_data / "video" / name))
            for _ in range(index + 1):
                ok, frames[key] = cap.read()
            cap.release()
            assert ok, name
        fraction = (skin_mask(frames[key][y0:y1, x0:x1], SkinConfig()) > 0).mean()
        if is_skin:
            assert fraction >= MIN_SKIN_FRACTION, f"{name} ({x0},{y0}): skin {fraction:.2f}"
        else:
            assert fraction <= MAX_BACKGROUND_FRACTION, f"{name} ({x0},{y0}): {fraction:.2f}"
