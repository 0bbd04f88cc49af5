"""Tracker settings: frozen, validated on construction, loadable from TOML."""

from __future__ import annotations

from pathlib import Path

import pytest

from tracking import ConfigError, InitConfig, MotionConfig, TrackerConfig


def test_defaults_learn_the_skin_from_the_face() -> None:
    config = TrackerConfig()
    assert config.skin.mode == "auto"
    assert TrackerConfig.paper().skin.mode == "fixed"
    assert config.features.use_harris
    assert 0 < config.head_motion.pullback < 1


def test_from_toml(tmp_path: Path) -> None:
    path = tmp_path / "tracker.toml"
    path.write_text(
        '[skin]\nmode = "adaptive"\ncr_min = 135\n[head_motion]\npullback = 0.9\n[face]\nsearch_every = 4\n'
    )
    config = TrackerConfig.from_toml(path)
    assert config.skin.cr_min == 135
    assert config.skin.cr_max == 160  # untouched keys keep their defaults
    assert config.head_motion.pullback == 0.9
    assert config.skin.mode == "adaptive"
    assert config.face.search_every == 4


def test_unknown_skin_mode_is_refused(tmp_path: Path) -> None:
    path = tmp_path / "tracker.toml"
    path.write_text('[skin]\nmode = "learned"\n')
    with pytest.raises(ConfigError, match=r"skin.mode must be one of \['fixed', 'adaptive', 'auto'\]"):
        TrackerConfig.from_toml(path)


def test_the_papers_equation_1_nick_from_toml(tmp_path: Path) -> None:
    path = tmp_path / "tracker.toml"
    path.write_text('[head_motion]\nnick_cue = "relative_motion"\ngamma_deg_per_px = 0.5\n')
    config = TrackerConfig.from_toml(path)
    assert config.head_motion.nick_cue == "relative_motion"
    assert config.head_motion.gamma_deg_per_px == 0.5
    path.write_text('[head_motion]\nnick_cue = "sideways"\n')
    with pytest.raises(ConfigError, match=r"nick_cue must be one of \['foreshortening', 'relative_motion'\]"):
        TrackerConfig.from_toml(path)


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ("[skn]\ncr_min = 1\n", r"unknown tracker config sections \['skn'\]"),
        ("[skin]\ncrmin = 1\n", r"unknown \[skin\] settings \['crmin'\]; valid keys: \["),
        ("[skin]\ncr_min = 300\n", r"skin.cr_min must be in \[0, 255\]"),
        ("skin = 3\n", r"\[skin\] must be a table"),
        ("[skin\n", "not valid TOML"),
    ],
)
def test_bad_toml_is_reported_with_the_file(tmp_path: Path, text: str, message: str) -> None:
    path = tmp_path / "tracker.toml"
    path.write_text(text)
    with pytest.raises(ConfigError, match=message):
        TrackerConfig.from_toml(path)


def test_missing_toml(tmp_path: Path) -> None:
    with pytest.raises(ConfigError, match="cannot read tracker config"):
        TrackerConfig.from_toml(tmp_path / "nope.toml")


def test_section_validation() -> None:
    with pytest.raises(ConfigError, match=r"init.head_aspect_min \(4.0\) must not exceed"):
        InitConfig(head_aspect_min=4.0)
    with pytest.raises(ConfigError, match=r"motion.velocity_smoothing must be in \(0, 1\]"):
        MotionConfig(velocity_smoothing=0.0)
