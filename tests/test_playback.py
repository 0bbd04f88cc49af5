"""Playing real EPFL gesture files on our avatar: the gestures read as themselves."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest

from retarget.avatar import HAND_GEOMS, load_avatar
from retarget.fba import read_fba
from retarget.fba.conversion import animation_to_poses

HANDS_TOUCH_M = 0.01  # hand geoms closer than this touch [m]


@pytest.fixture(scope="module")
def avatar():
    return load_avatar()


def _hands(avatar, poses):
    out = []
    for q in poses:
        data = avatar.new_data(q)
        out.append((avatar.site_position(data, "r_hand"), avatar.site_position(data, "l_hand")))
    return np.array(out)


def _hand_gap(avatar, data) -> float:
    """Closest distance between the right and the left hand geoms [m] (negative: overlap)."""
    model = avatar.model
    fromto = np.zeros(6)
    geoms = {s: [model.geom(f"{s}_{g}").id for g in HAND_GEOMS] for s in "rl"}
    return min(mujoco.mj_geomDistance(model, data, i, j, 1.0, fromto) for i in geoms["r"] for j in geoms["l"])


def test_clap_brings_the_hands_together_in_front_of_the_chest(avatar, shared_data):
    anim = read_fba(shared_data / "fba/vreng/bap_2020/clap.bap", source_unit="deg*555.6")
    poses, _ = animation_to_poses(avatar, bap=anim)
    gaps = []
    for q in poses:
        data = avatar.new_data(q)
        mujoco.mj_forward(avatar.model, data)
        gaps.append(_hand_gap(avatar, data))
    gaps = np.array(gaps)
    touching = np.flatnonzero(gaps < HANDS_TOUCH_M)
    assert gaps[0] > 0.3, "the hands start apart"
    assert touching.size >= 2, f"the hands never meet (closest {gaps.min() * 100:.1f} cm)"
    after_first = gaps[touching[0] :]
    assert after_first.max() > 3 * HANDS_TOUCH_M, "they part again between claps"
    data = avatar.new_data(poses[touching[0]])
    hands = np.array([avatar.site_position(data, f"{s}_hand") for s in "rl"])
    middle = hands.mean(axis=0)
    chest_front = data.xpos[avatar.model.body("t6").id][1] - 0.1
    assert middle[1] < chest_front, "the hands meet in front of the body"
    assert abs(middle[0]) < 0.05, "near the midline"
    assert middle[2] > data.xpos[avatar.model.body("l3").id][2], "above the belly"


def test_welcome_opens_both_arms(avatar, shared_data):
    anim = read_fba(shared_data / "fba/vreng/bap_2020/welcome.bap")
    poses, _ = animation_to_poses(avatar, bap=anim)
    hands = _hands(avatar, poses)
    spread = hands[:, 1, 0] - hands[:, 0, 0]  # left hand x minus right hand x
    assert spread.max() > spread[0] + 0.4, "the arms open to the sides"
    k = int(np.argmax(spread))
    assert hands[k, 0, 0] < hands[0, 0, 0] - 0.15 and hands[k, 1, 0] > hands[0, 1, 0] + 0.15
