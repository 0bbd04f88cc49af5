"""Avatar poses <-> BAP/FAP: exact round trips and signs tested by where the body goes."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest

from retarget.avatar import load_avatar
from retarget.fba import NUM_BAPS, NUM_FAPS, FbaAnimation, read_bap, read_fap, write_bap, write_fap
from retarget.fba.conversion import FbaMap, animation_to_poses, fba_map, poses_to_animations
from retarget.fba.tables import bap_by_name, fap_by_name

MOVE_M = 0.02  # a joint move of ~45 deg shifts the segment end by much more than this [m]


@pytest.fixture(scope="module")
def avatar():
    return load_avatar()


def _random_poses(avatar, n: int, seed: int) -> np.ndarray:
    lo, hi = avatar.lower_upper()
    return np.random.default_rng(seed).uniform(lo, hi, size=(n, avatar.model.nq))


def test_bap_round_trip_is_exact_to_the_unit(avatar):
    fmap = fba_map(avatar)
    for q in _random_poses(avatar, 200, 1):
        baps = fmap.pose_to_baps(q)
        back = avatar.rest_qpos
        fmap.apply_baps(baps, fmap.bap_mask, back)
        np.testing.assert_array_equal(fmap.pose_to_baps(back), baps)


def test_fap_round_trip_is_exact_to_the_unit(avatar):
    fmap = fba_map(avatar)
    for q in _random_poses(avatar, 200, 2):
        q[[j.qpos_index for j in avatar.joints if j.name.startswith("vc4_")]] = 0.0  # head FAP = skullbase
        faps = fmap.pose_to_faps(q)
        back = avatar.rest_qpos
        fmap.apply_faps(faps, fmap.fap_mask, back)
        np.testing.assert_array_equal(fmap.pose_to_faps(back), faps)


def test_file_round_trip_through_bap_and_fap_text(avatar, tmp_path):
    poses = _random_poses(avatar, 30, 3)
    bap, fap = poses_to_animations(avatar, poses, fps=25.0, name="roundtrip")
    for version in ("3.1", "3.2"):
        read = read_bap(write_bap(bap, tmp_path / f"a{version}.bap", version=version))
        np.testing.assert_array_equal(read.values[:, :186], bap.values[:, :186])
    read_f = read_fap(write_fap(fap, tmp_path / "a.fap"))
    np.testing.assert_array_equal(read_f.values, fap.values)
    back, report = animation_to_poses(avatar, bap=read_bap(tmp_path / "a3.2.bap"), fap=read_f)
    assert report.total == 0
    again, _ = poses_to_animations(avatar, back, fps=25.0)
    np.testing.assert_array_equal(again.values, bap.values)


def _single(avatar, *, bap: dict | None = None, fap: dict | None = None) -> mujoco.MjData:
    """Data posed by one frame of the given BAP/FAP values {name: value}."""
    anims = {}
    for kind, given, lookup, n in (
        ("bap", bap, bap_by_name, NUM_BAPS),
        ("fap", fap, fap_by_name, NUM_FAPS),
    ):
        if given:
            values = np.zeros((1, n), dtype=np.int64)
            mask = np.zeros((1, n), dtype=bool)
            for name, value in given.items():
                values[0, lookup(name).id - 1] = value
                mask[0, lookup(name).id - 1] = True
            anims[kind] = FbaAnimation(
                kind=kind,
                version="3.2" if kind == "bap" else "2.1",
                name="t",
                fps=25,
                values=values,
                mask=mask,
            )
    poses, _ = animation_to_poses(avatar, **anims)
    return avatar.new_data(poses[0])


def _site(avatar, data, name):
    return avatar.site_position(data, name)


def _body(avatar, data, name):
    return data.xpos[avatar.model.body(name).id].copy()


DEG45 = 78540  # 45 deg [1e-5 rad]


def test_positive_shoulder_flexion_raises_the_arm_forward(avatar):
    rest = avatar.new_data()
    for side in ("r", "l"):
        moved = _single(avatar, bap={f"{side}_shoulder_flexion": 2 * DEG45})
        d = _site(avatar, moved, f"{side}_hand") - _site(avatar, rest, f"{side}_hand")
        assert d[1] < -0.3 and d[2] > 0.3  # forward (-y) and up


def test_positive_elbow_flexion_bends_the_elbow(avatar):
    rest = avatar.new_data()
    moved = _single(avatar, bap={"r_elbow_flexion": 2 * DEG45})
    d = _site(avatar, moved, "r_hand") - _site(avatar, rest, "r_hand")
    assert d[1] < -0.2 and d[2] > 0.15  # the forearm swings forward and up


def test_abduction_raises_the_arms_sideways(avatar):
    rest = avatar.new_data()
    left = _single(avatar, bap={"l_shoulder_abduct": 2 * DEG45})
    assert (_site(avatar, left, "l_hand") - _site(avatar, rest, "l_hand"))[0] > 0.3  # to its left
    # One H-Anim axis for both sides (as in the EPFL files): the right arm goes out with a minus.
    right = _single(avatar, bap={"r_shoulder_abduct": -2 * DEG45})
    assert (_site(avatar, right, "r_hand") - _site(avatar, rest, "r_hand"))[0] < -0.3


def test_wrist_flexion_bends_towards_the_palm_on_both_sides(avatar):
    rest = avatar.new_data()
    for side, medial in (("r", 1.0), ("l", -1.0)):
        moved = _single(avatar, bap={f"{side}_wrist_flexion": DEG45})
        dx = (_site(avatar, moved, f"{side}_hand") - _site(avatar, rest, f"{side}_hand"))[0]
        assert medial * dx > MOVE_M / 2


def test_head_pitch_nods_down_and_head_yaw_turns_to_the_avatars_left(avatar):
    rest = avatar.new_data()
    for fap, bap in (("head_pitch", "skullbase_tilt"), ("head_yaw", "skullbase_torsion")):
        for data in (_single(avatar, fap={fap: 30000}), _single(avatar, bap={bap: 30000})):
            d = _site(avatar, data, "nose_bottom") - _site(avatar, rest, "nose_bottom")
            if fap == "head_pitch":
                assert d[2] < -MOVE_M / 2  # the nose goes down
            else:
                assert d[0] > MOVE_M / 2  # the nose goes to the avatar's left (+x)


def test_head_roll_tilts_the_top_of_the_head_to_the_right(avatar):
    rest = avatar.new_data()
    moved = _single(avatar, fap={"head_roll": 30000})
    skull = avatar.model.body("skull").id
    top = moved.xmat[skull].reshape(3, 3) @ [0, 0, 1]
    assert top[0] < -0.2  # the top of the head leans to the avatar's right (-x)
    assert (_body(avatar, moved, "r_eyeball") - _body(avatar, rest, "r_eyeball"))[2] < 0  # right eye drops


def test_face_faps_move_the_face_rig_as_the_standard_says(avatar):
    rest = avatar.new_data()
    irisd = avatar.fapu.irisd
    jaw = _single(avatar, fap={"open_jaw": 400})
    assert (_site(avatar, jaw, "chin_tip") - _site(avatar, rest, "chin_tip"))[2] < -0.005
    shut = _single(avatar, fap={"close_t_l_eyelid": 1024})
    moved = _body(avatar, shut, "l_upper_eyelid") - _body(avatar, rest, "l_upper_eyelid")
    assert moved[2] == pytest.approx(-irisd, rel=1e-3)  # one iris diameter down: closed
    look = _single(avatar, fap={"yaw_l_eyeball": 20000, "pitch_r_eyeball": 20000})
    gaze_l = look.xmat[avatar.model.body("l_eyeball").id].reshape(3, 3) @ [0, -1, 0]
    gaze_r = look.xmat[avatar.model.body("r_eyeball").id].reshape(3, 3) @ [0, -1, 0]
    assert gaze_l[0] > 0.1 and gaze_r[2] < -0.1  # left eye looks to its left, right eye down
    brow = _single(avatar, fap={"raise_l_i_eyebrow": 200, "raise_r_m_eyebrow": 200})
    assert (_body(avatar, brow, "l_inner_eyebrow") - _body(avatar, rest, "l_inner_eyebrow"))[2] > 0
    assert (_body(avatar, brow, "r_outer_eyebrow") - _body(avatar, rest, "r_outer_eyebrow"))[2] > 0
    smile = _single(avatar, fap={"stretch_l_cornerlip_o": 200, "raise_r_cornerlip": 200})
    assert (_body(avatar, smile, "l_cornerlip") - _body(avatar, rest, "l_cornerlip"))[0] > 0
    assert (_body(avatar, smile, "r_cornerlip") - _body(avatar, rest, "r_cornerlip"))[2] > 0


def test_values_beyond_the_limits_are_clipped_and_reported(avatar):
    values = np.zeros((1, NUM_BAPS), dtype=np.int64)
    mask = np.zeros((1, NUM_BAPS), dtype=bool)
    idx = bap_by_name("r_elbow_flexion").id - 1
    values[0, idx], mask[0, idx] = -50000, True  # hyperextension
    anim = FbaAnimation(kind="bap", version="3.2", name="t", fps=25, values=values, mask=mask)
    poses, report = animation_to_poses(avatar, bap=anim)
    assert poses[0, avatar.joint("r_elbow_flexion").qpos_index] == 0.0
    assert report.clipped == {"r_elbow_flexion": 1}


def test_a_joint_whose_bap_is_scaled_and_offset_round_trips():
    """``bap_scale``/``bap_offset`` (a map's joint turning the other way, or zero at another angle):
    BAP = scale * (angle - offset) out, and back."""
    import dataclasses

    shipped = load_avatar()
    name = "r_shoulder_flexion"
    joints = tuple(
        dataclasses.replace(j, bap_scale=-1.0, bap_offset=0.2) if j.name == name else j
        for j in shipped.joints
    )
    avatar = dataclasses.replace(shipped, joints=joints)
    joint = avatar.joint(name)
    fmap = FbaMap(avatar)
    q = avatar.rest_qpos.copy()
    q[joint.qpos_index] = 0.5
    baps = fmap.pose_to_baps(q)
    assert baps[joint.bap - 1] == round(-1.0 * (0.5 - 0.2) / 1e-5)
    plain = FbaMap(shipped).pose_to_baps(q)
    others = np.arange(len(baps)) != joint.bap - 1
    np.testing.assert_array_equal(baps[others], plain[others])  # the other joints as before
    back = avatar.rest_qpos.copy()
    fmap.apply_baps(baps, fmap.bap_mask, back)
    assert back[joint.qpos_index] == pytest.approx(0.5, abs=1e-5)
