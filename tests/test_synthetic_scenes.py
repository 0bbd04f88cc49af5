"""Randomised synthetic scenes (``retarget.synthetic_scenes``): the tracker in other rooms and light.

Three of the scorecard's conditions run here on a shorter script (rest, wave, head turns, nods); the
whole scorecard is ``scripts/eval_scenes.py`` (README, Tracking). The criteria are issue 12's: hands
<= 8 px median, covered on >= 90 % of the frames they are in view, no hand reported TRACKED while out
of view, turn and nick correlate with the neck's at r >= 0.8.
"""

from __future__ import annotations

import math
from pathlib import Path

import pytest

from retarget.synthetic_scenes import CONDITIONS, SCENE_SCRIPT, build_scene_avatar, render_scene, score_scene
from tracking import Tracker, VideoFileSource

HAND_MEDIAN_PX = 8.0
MIN_COVERAGE = 0.90
MIN_CORR = 0.8
SHORT_SCRIPT = tuple(s for s in SCENE_SCRIPT if s[0] in ("rest", "wave", "head_turns", "head_nods"))[:4]
BY_NAME = {c.name: c for c in CONDITIONS}


@pytest.mark.slow  # a rendered scene tracked end to end (5-9 s each)
@pytest.mark.parametrize("name", ["wall_wood", "desk_wood", "light_warm"])
def test_scene_meets_the_scorecard(tmp_path: Path, name: str) -> None:
    clip = render_scene(tmp_path, BY_NAME[name], seed=0, script=SHORT_SCRIPT)
    tracker = Tracker()
    with VideoFileSource(clip.video) as source:
        observations = [tracker.process(f.image, f.timestamp_s) for f in source]
    s = score_scene(name, observations, clip.ground_truth)
    assert s.head_found >= 0.95
    for side in ("right", "left"):
        assert s.ghost_frames[side] == 0, f"{side}: {s.ghost_frames[side]} ghost frames"
        if math.isfinite(s.coverage[side]):
            assert s.coverage[side] >= MIN_COVERAGE, f"{side}: coverage {s.coverage[side]:.0%}"
            assert s.hand_median_px[side] <= HAND_MEDIAN_PX, f"{side}: {s.hand_median_px[side]:.1f} px"
    assert s.turn_r >= MIN_CORR and s.nick_r >= MIN_CORR, f"turn {s.turn_r:.2f} nick {s.nick_r:.2f}"


def test_scene_models_keep_the_avatar_and_change_its_looks() -> None:
    base = build_scene_avatar(BY_NAME["baseline"])
    dark = build_scene_avatar(BY_NAME["skin_very_dark"])
    desk = build_scene_avatar(BY_NAME["desk_wood"])
    assert base.model.nq == dark.model.nq == desk.model.nq
    skin = base.model.material("skin").id
    assert dark.model.mat_rgba[skin][:3].sum() < 0.5 * base.model.mat_rgba[skin][:3].sum()
    assert desk.model.geom("desk").size[0] > 0.5
    with pytest.raises(KeyError):
        base.model.geom("desk")
    assert "face" in [desk.model.camera(i).name for i in range(desk.model.ncam)]
