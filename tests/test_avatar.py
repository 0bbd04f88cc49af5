"""The avatar model: generated from its design data, H-Anim names, proportions, limits, cameras."""

from __future__ import annotations

import math

import mujoco
import numpy as np
import pytest

from retarget.avatar import load_avatar
from retarget.avatar_builder import build_avatar_xml
from retarget.exceptions import AvatarError
from retarget.fba.tables import BAPS, FAPS
from retarget.resources import avatar_model_dir, load_toml

LENGTH_TOLERANCE_M = 1e-6


@pytest.fixture(scope="module")
def avatar():
    return load_avatar()


def _body_distance(model, data, a: str, b: str) -> float:
    return float(np.linalg.norm(data.xpos[model.body(a).id] - data.xpos[model.body(b).id]))


def test_shipped_mjcf_is_up_to_date_with_avatar_toml():
    shipped = (avatar_model_dir() / "avatar.xml").read_text()
    assert shipped == build_avatar_xml(), "run `python -m retarget.avatar_builder` to regenerate"


def test_every_joint_carries_a_bap_or_fap_named_after_it(avatar):
    for joint in avatar.joints:
        assert (joint.bap is None) != (joint.fap is None), joint.name
        if joint.bap is not None:
            spec = BAPS[joint.bap - 1]
            assert spec.name == joint.name
            assert joint.name.startswith(spec.hanim_joint)  # H-Anim joint + degree of freedom
        else:
            assert FAPS[joint.fap - 1].name in (joint.name, joint.name + "_o"), joint.name


def test_the_avatar_has_the_issue_degrees_of_freedom(avatar):
    names = {j.name for j in avatar.joints}
    for side in ("r", "l"):
        for dof in (
            "shoulder_flexion",
            "shoulder_abduct",
            "shoulder_twisting",
            "elbow_flexion",
            "elbow_twisting",
            "wrist_flexion",
            "wrist_pivot",
        ):
            assert f"{side}_{dof}" in names
    assert {"skullbase_tilt", "skullbase_torsion", "skullbase_roll"} <= names
    for face in (
        "open_jaw",
        "close_t_l_eyelid",
        "close_t_r_eyelid",
        "yaw_l_eyeball",
        "pitch_r_eyeball",
        "raise_l_i_eyebrow",
        "stretch_r_cornerlip",
        "raise_l_cornerlip",
    ):
        assert face in names
    assert {"r_hand", "l_hand"} <= {avatar.model.site(i).name for i in range(avatar.model.nsite)}


def test_joint_ranges_are_human(avatar):
    for side in ("r", "l"):
        lo, hi = np.degrees(avatar.joint(f"{side}_elbow_flexion").range)
        assert lo == pytest.approx(0.0) and hi == pytest.approx(145.0)  # no hyperextension
        lo, hi = np.degrees(avatar.joint(f"{side}_shoulder_flexion").range)
        assert lo < 0 < 150 < hi <= 180
    lo, hi = np.degrees(avatar.joint("skullbase_torsion").range)
    assert -60 < lo < 0 < hi < 60


@pytest.mark.parametrize("height_m", [1.55, 1.75, 1.95])
def test_segment_lengths_follow_winter_proportions(height_m):
    design = load_toml(avatar_model_dir() / "avatar.toml")["proportions"]
    model = mujoco.MjModel.from_xml_string(build_avatar_xml(height_m))
    data = mujoco.MjData(model)
    mujoco.mj_kinematics(model, data)
    for side in ("r", "l"):
        upper = _body_distance(model, data, f"{side}_upperarm", f"{side}_forearm")
        fore = _body_distance(model, data, f"{side}_forearm", f"{side}_hand")
        assert upper == pytest.approx(design["upper_arm"] * height_m, abs=LENGTH_TOLERANCE_M)
        assert fore == pytest.approx(design["forearm"] * height_m, abs=LENGTH_TOLERANCE_M)
        shoulder_z = data.xpos[model.body(f"{side}_upperarm").id][2]
        assert shoulder_z == pytest.approx(design["shoulder"] * height_m, abs=LENGTH_TOLERANCE_M)


def test_implausible_height_is_refused():
    with pytest.raises(AvatarError, match=r"height must be within \[1.0, 2.5\] m"):
        build_avatar_xml(0.3)


def test_rest_keyframe_is_the_hanim_default_and_hands_hang_down(avatar):
    assert np.all(avatar.rest_qpos == 0.0)
    data = avatar.new_data()
    for side in ("r", "l"):
        hand = avatar.site_position(data, f"{side}_hand")
        shoulder = data.xpos[avatar.model.body(f"{side}_upperarm").id]
        np.testing.assert_allclose(hand[:2], shoulder[:2], atol=1e-9)  # straight below
        assert hand[2] < shoulder[2] - 0.5


def test_offscreen_buffer_cameras_and_the_papers_operator_camera(avatar):
    model = avatar.model
    assert model.vis.global_.offwidth >= 1280 and model.vis.global_.offheight >= 720
    assert model.vis.quality.shadowsize == 0 and model.vis.quality.offsamples == 0
    data = avatar.new_data()
    mujoco.mj_camlight(model, data)
    cam = model.camera("operator").id
    head_top = avatar.height_m
    assert data.cam_xpos[cam][2] - head_top == pytest.approx(0.4)
    view = -data.cam_xmat[cam].reshape(3, 3)[:, 2]  # cameras look along their -z
    assert math.degrees(math.asin(-view[2])) == pytest.approx(30.0)
    assert view[1] > 0  # towards the avatar, which faces -y
    # The default render camera ("front") faces the avatar level and frames its head and hands.
    front = model.camera("front").id
    R_wc = data.cam_xmat[front].reshape(3, 3)
    np.testing.assert_allclose(-R_wc[:, 2], [0.0, 1.0, 0.0], atol=1e-9)  # level, towards the avatar
    half_fovy = math.radians(model.cam_fovy[front]) / 2
    half_fovx = math.atan(math.tan(half_fovy) * 4 / 3)  # the default 640x480 render
    head_top = data.xpos[model.body("skull").id].copy()
    head_top[2] = avatar.height_m
    points = {"head top": head_top, **{s: avatar.site_position(data, f"{s}_hand") for s in ("r", "l")}}
    for name, point in points.items():
        x, y, depth = R_wc.T @ (point - data.cam_xpos[front]) * [1, 1, -1]
        assert depth > 0, name
        assert abs(math.atan2(x, depth)) < half_fovx and abs(math.atan2(y, depth)) < half_fovy, name


def test_fapu_measured_on_the_neutral_face(avatar):
    f = avatar.fapu
    assert 0.008 < f.irisd < 0.014 and 0.055 < f.es < 0.075 and 0.03 < f.ens < 0.06
    assert 0.015 < f.mns < 0.03 and 0.04 < f.mw < 0.06


def test_unknown_joint_error_lists_the_joints(avatar):
    with pytest.raises(AvatarError, match=r"unknown joint 'l_elbw'.*l_elbow_flexion"):
        avatar.joint("l_elbw")
