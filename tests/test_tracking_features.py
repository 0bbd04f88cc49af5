"""Facial features: Harris corners on the face, LK tracking, discarding under occlusion."""

from __future__ import annotations

import numpy as np
import pytest

from tracking import Box, ConfigError, FaceFeatureTracker, FeatureConfig
from tracking.scene2d import CLOTH_BGR, HeadSpec, render_scene

SHIFT_TOL_PX = 0.3
HEAD_BOX = Box(270, 130, 371, 271)


def face(shift: tuple[float, float] = (0.0, 0.0)) -> np.ndarray:
    return render_scene((640, 480), head=HeadSpec((320 + shift[0], 200 + shift[1]), axes=(50, 70)), noise=0.0)


def test_corners_are_found_inside_the_head_box() -> None:
    features = FaceFeatureTracker()
    count = features.prepare(face(), HEAD_BOX)
    assert FeatureConfig().min_features <= count <= FeatureConfig().max_features
    points = features.points_px
    assert np.all((points >= (HEAD_BOX.x0, HEAD_BOX.y0)) & (points < (HEAD_BOX.x1, HEAD_BOX.y1)))


def test_translation_is_tracked_to_sub_pixel_accuracy() -> None:
    features = FaceFeatureTracker()
    features.prepare(face(), HEAD_BOX)
    step = features.track(face((2.0, -1.0)))
    assert step.tracked >= 10
    dx, dy = step.median_displacement()
    assert dx == pytest.approx(2.0, abs=SHIFT_TOL_PX)
    assert dy == pytest.approx(-1.0, abs=SHIFT_TOL_PX)


def test_occluded_features_are_discarded() -> None:
    features = FaceFeatureTracker()
    features.prepare(face(), HEAD_BOX)
    before = features.points_px
    covered = face()
    covered[130:200, 260:380] = CLOTH_BGR  # a sleeve over the upper half of the face
    step = features.track(covered)
    upper = before[:, 1] < 200
    assert upper.any()
    assert step.tracked <= (~upper).sum() + 2, "features under the occluder were kept"


def test_redetects_when_too_few_remain() -> None:
    features = FaceFeatureTracker(FeatureConfig(min_features=20, max_features=30))
    features.prepare(face(), HEAD_BOX)
    blank = np.zeros((480, 640, 3), np.uint8)
    step = features.track(blank)
    assert step.tracked < 20
    assert features.prepare(face(), HEAD_BOX) >= 20


def test_reset_forgets() -> None:
    features = FaceFeatureTracker()
    features.prepare(face(), HEAD_BOX)
    features.reset()
    assert len(features.points_px) == 0
    assert features.track(face()).tracked == 0


def test_invalid_config() -> None:
    with pytest.raises(ConfigError, match="min_features <= max_features"):
        FeatureConfig(min_features=50, max_features=10)
