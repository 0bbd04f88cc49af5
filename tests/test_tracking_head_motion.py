"""Head turn and nick: equations 1 and 2 for the turn, the features' foreshortening for the nick."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from tracking import (
    ConfigError,
    FeatureStep,
    HeadMotionConfig,
    HeadMotionEstimator,
    Tracker,
    TrackerConfig,
)
from tracking.head_motion import vertical_scale
from tracking.scene2d import HeadSpec, render_scene

SIZE = (640, 480)
AMPLITUDE_PX = 6.0
PERIOD_FRAMES = 40
MIN_RESPONSE_CORR = 0.9  # turn rate vs. rate of the texture shift
MAX_TRANSLATION_TURN_STD_DEG = 0.5
MIN_ROTATION_TURN_STD_DEG = 2.0
MAX_CROSS_TALK_STD_DEG = 0.5
COMPRESSION = 0.08  # peak vertical compression of the texture (a nod of ~5 deg seen from 30 deg above)


def run(
    texture: tuple[float, float],
    translation: tuple[float, float],
    frames: int = 120,
    *,
    compression: float = 0.0,
    config: TrackerConfig | None = None,
):
    """Track a head whose texture shifts, compresses vertically or whose outline moves (sine)."""
    tracker = Tracker(config or PAPER)
    shifts, rows = [], []
    for t in range(frames):
        s = math.sin(2 * math.pi * t / PERIOD_FRAMES)
        centre = (320 + translation[0] * s, 200 + translation[1] * s)
        shift = (texture[0] * s, texture[1] * s)
        head = HeadSpec(centre, texture_shift=shift, texture_scale_y=1.0 - compression * s)
        obs = tracker.process(render_scene(SIZE, head=head, seed=t), t / 30.0)
        shifts.append((*shift, compression * s))
        rows.append((obs.turn_deg, obs.nick_deg, obs.turn_rate_deg, obs.nick_rate_deg))
    return np.diff(np.asarray(shifts), axis=0), np.asarray(rows)[1:]


# Scenes of skin-coloured ellipses: no face a detector would find; the paper's mode tracks them.
PAPER = TrackerConfig.paper()
PAPER_NICK = dataclasses.replace(PAPER, head_motion=HeadMotionConfig(nick_cue="relative_motion"))


def test_turn_follows_texture_motion_not_translation() -> None:
    dshift, rows = run((AMPLITUDE_PX, 0.0), (0.0, 0.0))
    assert np.corrcoef(rows[10:, 2], dshift[10:, 0])[0, 1] >= MIN_RESPONSE_CORR  # sign: > 0
    assert rows[10:, 0].std() >= MIN_ROTATION_TURN_STD_DEG
    assert rows[10:, 1].std() <= MAX_CROSS_TALK_STD_DEG
    _, rows = run((0.0, 0.0), (3 * AMPLITUDE_PX, 0.0))  # three times larger, but a translation
    assert rows[10:, 0].std() <= MAX_TRANSLATION_TURN_STD_DEG


def test_nick_follows_vertical_foreshortening_not_translation() -> None:
    """The default nick cue: the features' vertical scale (a nod seen from a camera above)."""
    dshift, rows = run((0.0, 0.0), (0.0, 0.0), compression=COMPRESSION)
    assert np.corrcoef(rows[10:, 3], dshift[10:, 2])[0, 1] >= MIN_RESPONSE_CORR  # compressed: down
    assert rows[10:, 1].std() >= MIN_ROTATION_TURN_STD_DEG
    assert rows[10:, 0].std() <= MAX_CROSS_TALK_STD_DEG
    for translation in ((0.0, 3 * AMPLITUDE_PX), (3 * AMPLITUDE_PX, 0.0)):
        _, rows = run((0.0, 0.0), translation)
        assert rows[10:, 1].std() <= MAX_TRANSLATION_TURN_STD_DEG, f"translation {translation}"
    _, rows = run((0.0, AMPLITUDE_PX), (0.0, 0.0))  # a vertical texture shift does not scale
    assert rows[10:, 1].std() <= MAX_CROSS_TALK_STD_DEG


def test_paper_nick_follows_vertical_texture_motion() -> None:
    """``nick_cue="relative_motion"``: equation 1 for the nick, as for the turn."""
    dshift, rows = run((0.0, AMPLITUDE_PX), (0.0, 0.0), config=PAPER_NICK)
    assert np.corrcoef(rows[10:, 3], dshift[10:, 1])[0, 1] >= MIN_RESPONSE_CORR  # down: > 0
    assert rows[10:, 0].std() <= MAX_CROSS_TALK_STD_DEG
    _, rows = run((0.0, 0.0), (0.0, 3 * AMPLITUDE_PX), config=PAPER_NICK)
    assert rows[10:, 1].std() <= MAX_TRANSLATION_TURN_STD_DEG


def step(dx: float, dy: float, n: int = 10) -> FeatureStep:
    rng = np.random.default_rng(0)
    before = rng.uniform(0, 100, (n, 2))
    return FeatureStep(before, before + (dx, dy))


def test_equations_1_and_2() -> None:
    config = HeadMotionConfig(gamma_deg_per_px=2.0, pullback=0.5, nick_cue="relative_motion")
    estimator = HeadMotionEstimator(config)
    m = estimator.update(step(3.0, -1.0), (50.0, 50.0), (51.0, 50.0), face_width_px=80)
    assert m.du_px == pytest.approx(2.0)  # features moved 3, the face pixels 1
    assert m.dv_px == pytest.approx(-1.0)
    assert m.turn_rate_deg == pytest.approx(math.degrees(math.sin(math.radians(4.0))))
    assert m.nick_rate_deg == pytest.approx(math.degrees(math.sin(math.radians(-2.0))))
    assert m.turn_deg == pytest.approx(m.turn_rate_deg)
    assert math.isnan(m.vertical_scale)  # the foreshortening cue's measure is not computed
    held = estimator.hold()  # no measurement: pulled back towards the centre
    assert held.turn_deg == pytest.approx(0.5 * m.turn_deg)
    assert not held.valid


def test_gamma_scales_with_face_width_by_default() -> None:
    estimator = HeadMotionEstimator()
    per_width = HeadMotionConfig().gamma_deg_per_face_width
    assert estimator.gamma(100.0) == pytest.approx(per_width / 100.0)
    assert estimator.gamma(50.0) == pytest.approx(2.0 * estimator.gamma(100.0))


def test_vertical_scale_is_robust_to_a_static_minority() -> None:
    rng = np.random.default_rng(1)
    before = rng.uniform(0, 100, (20, 2))
    after = before.copy()
    after[:, 1] = 50 + 0.95 * (before[:, 1] - 50) + 2.0  # compressed 5 % and moved down
    after[:4] = before[:4]  # a static overlay (a watermark) under four features
    assert vertical_scale(before, after, min_separation_px=10.0) == pytest.approx(0.95, abs=0.01)
    assert math.isnan(vertical_scale(before[:3], after[:3], min_separation_px=10.0))


def test_foreshortening_nick_and_its_sign() -> None:
    estimator = HeadMotionEstimator(HeadMotionConfig(pullback=0.5, nick_pullback=0.5))
    rng = np.random.default_rng(2)
    before = rng.uniform(0, 100, (16, 2))
    after = before * (1.0, 0.98)  # vertically compressed by 2 %: the head tilts down
    m = estimator.update(FeatureStep(before, after), (50.0, 50.0), (50.0, 49.0), 100.0, 130.0)
    expected = math.degrees(math.sin(math.radians(HeadMotionConfig().nick_foreshortening_deg * 0.02)))
    assert m.nick_rate_deg == pytest.approx(expected, rel=1e-6) and m.nick_rate_deg > 0
    assert m.vertical_scale == pytest.approx(0.98)


def test_pullback_returns_to_centre() -> None:
    estimator = HeadMotionEstimator(HeadMotionConfig(gamma_deg_per_px=1.0, pullback=0.9))
    estimator.update(step(5.0, 0.0), (0.0, 0.0), (0.0, 0.0), face_width_px=80)
    for _ in range(60):
        last = estimator.hold()
    assert abs(last.turn_deg) < 0.01


def test_too_few_features_or_outliers_give_no_change() -> None:
    estimator = HeadMotionEstimator(HeadMotionConfig(gamma_deg_per_px=1.0))
    assert not estimator.update(step(5.0, 0.0, n=2), (0, 0), (0, 0), 80).valid
    big = estimator.update(step(40.0, 0.0), (0, 0), (0, 0), 80)
    assert not big.valid and big.turn_rate_deg == 0.0


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"pullback": 1.0}, r"pullback must be in \[0, 1\)"),
        ({"gamma_deg_per_px": 0.0}, "gamma_deg_per_px must be > 0"),
        ({"gamma_deg_per_face_width": -1.0}, "gamma_deg_per_face_width must be > 0"),
        ({"nick_pullback": 1.0}, r"nick_pullback must be in \[0, 1\)"),
        ({"nick_cue": "eq1"}, r"nick_cue must be one of \['foreshortening', 'relative_motion'\]"),
    ],
)
def test_invalid_config(kwargs: dict, message: str) -> None:
    with pytest.raises(ConfigError, match=message):
        HeadMotionConfig(**kwargs)


def test_fixed_paper_gamma_in_the_tracker() -> None:
    config = dataclasses.replace(PAPER, head_motion=HeadMotionConfig(gamma_deg_per_px=0.5))
    tracker = Tracker(config)
    for t in range(PERIOD_FRAMES // 4):  # the texture moves right: turn grows
        shift = (AMPLITUDE_PX * math.sin(2 * math.pi * t / PERIOD_FRAMES), 0.0)
        obs = tracker.process(render_scene(SIZE, head=HeadSpec((320, 200), texture_shift=shift)), 0)
    assert obs.found and obs.turn_deg > 0


def test_nick_pullback_factor_falls_back_to_the_turn_factor() -> None:
    assert HeadMotionConfig(pullback=0.9, nick_pullback=None).nick_pullback_factor == 0.9
    assert HeadMotionConfig(pullback=0.9, nick_pullback=0.8).nick_pullback_factor == 0.8


def test_the_paper_camera_keeps_the_default_nick_cue() -> None:
    assert HeadMotionConfig().for_camera(30.0) == HeadMotionConfig()


@pytest.mark.parametrize("tilt_deg", [0.0, 14.9, -20.0])
def test_a_frontal_camera_gets_equation_1_for_the_nick(tilt_deg: float) -> None:
    config = HeadMotionConfig().for_camera(tilt_deg)
    assert config.nick_cue == "relative_motion"
    assert config.nick_foreshortening_deg == HeadMotionConfig().nick_foreshortening_deg
    assert config.pullback == HeadMotionConfig().pullback


def test_the_foreshortening_gain_follows_the_camera_tilt() -> None:
    """The foreshortening of a nod is tan(tilt) times the nod: a steeper camera sees more of it."""
    steep = HeadMotionConfig().for_camera(45.0)
    assert steep.nick_cue == "foreshortening"
    expected = (
        HeadMotionConfig().nick_foreshortening_deg * math.tan(math.radians(30)) / math.tan(math.radians(45))
    )
    assert steep.nick_foreshortening_deg == pytest.approx(expected)
    assert HeadMotionConfig(nick_cue="relative_motion").for_camera(20.0).nick_cue == "foreshortening"


def test_a_camera_tilt_must_be_finite() -> None:
    with pytest.raises(ConfigError, match="finite angle"):
        HeadMotionConfig().for_camera(math.nan)
