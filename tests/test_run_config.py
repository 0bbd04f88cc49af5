"""One config file for a run: the retargeting's sections and the tracker's."""

from __future__ import annotations

from pathlib import Path

import pytest

from retarget.config import RunConfig
from retarget.exceptions import ConfigError
from retarget.run import tracker_config


def _write(tmp_path: Path, text: str) -> Path:
    path = tmp_path / "run.toml"
    path.write_text(text)
    return path


def test_tracker_sections_in_the_run_config(tmp_path: Path) -> None:
    config = RunConfig.from_toml(
        _write(tmp_path, '[camera]\ntilt_down_deg = 0\n[skin]\nmode = "fixed"\n[face]\nconfirm_every = 10\n')
    )
    assert config.tracker is not None
    tracker = tracker_config(config)
    assert tracker.skin.mode == "fixed" and tracker.face.confirm_every == 10
    assert tracker.head_motion.nick_cue == "relative_motion"  # the frontal camera's cue
    own = RunConfig.from_toml(
        _write(tmp_path, '[head_motion]\nnick_cue = "foreshortening"\n[camera]\ntilt_down_deg = 0\n')
    )
    assert tracker_config(own).head_motion.nick_cue == "foreshortening"  # the file's choice stands
    assert tracker_config(RunConfig()).skin.mode == "auto"


def test_tracker_mistakes_name_the_file_and_the_key(tmp_path: Path) -> None:
    with pytest.raises(ConfigError, match=r"run.toml: unknown \[skin\] settings \['colour'\]"):
        RunConfig.from_toml(_write(tmp_path, "[skin]\ncolour = 1\n"))
    with pytest.raises(ConfigError, match=r"run.toml: .*skin.mode must be one of"):
        RunConfig.from_toml(_write(tmp_path, '[skin]\nmode = "learned"\n'))
    with pytest.raises(ConfigError, match=r"unknown section\(s\) \['trackr'\]; valid: \[.*'skin'"):
        RunConfig.from_toml(_write(tmp_path, "[trackr]\nx = 1\n"))
