"""The synthetic operator: its ground truth agrees with what the camera renders."""

from __future__ import annotations

import copy
import csv

import cv2
import mujoco
import numpy as np
import pytest

from retarget.avatar import load_avatar
from retarget.camera import project
from retarget.synthetic import (
    GROUND_TRUTH_HEADER,
    operator_projection,
    script_poses,
)

SILHOUETTE_AGREEMENT_PX = 2.0
WIDTH, HEIGHT = 640, 480


@pytest.fixture(scope="module")
def avatar():
    return load_avatar()


@pytest.fixture(scope="module")
def clip(synthetic_clip):
    return synthetic_clip


def test_projection_matches_the_rendered_silhouettes(avatar):
    """The projection matrix puts geom centres where MuJoCo draws them: each geom is rendered
    alone (segmentation, no occluders) and its silhouette centroid compared with the projection."""
    model = copy.copy(avatar.model)
    poses, _ = script_poses(avatar, fps=5.0)
    renderer = mujoco.Renderer(model, height=HEIGHT, width=WIDTH)
    renderer.enable_segmentation_rendering()
    data = mujoco.MjData(model)
    option = mujoco.MjvOption()
    option.geomgroup[:] = 0
    option.geomgroup[5] = 1
    worst = 0.0
    checked = 0
    for q in poses[::4]:
        data.qpos[:] = q
        mujoco.mj_kinematics(model, data)
        mujoco.mj_camlight(model, data)
        P = operator_projection(avatar, data, camera="operator", width=WIDTH, height=HEIGHT)
        for name in ("r_palm", "l_palm", "head", "chest"):
            gid = model.geom(name).id
            model.geom_group[:] = 0
            model.geom_group[gid] = 5  # only this geom is drawn
            renderer.update_scene(data, camera="operator", scene_option=option)
            seg = renderer.render()
            ys, xs = np.nonzero(seg[..., 0] == gid)
            if len(xs) < 100 or xs.min() == 0 or xs.max() == WIDTH - 1 or ys.max() == HEIGHT - 1:
                continue  # too small or cut by the border: the centroid is not the centre
            centroid = np.array([xs.mean(), ys.mean()])  # OpenCV pixel-centre convention
            worst = max(worst, float(np.linalg.norm(centroid - project(P, data.geom_xpos[gid]))))
            checked += 1
    renderer.close()
    assert checked > 20
    assert worst < SILHOUETTE_AGREEMENT_PX, f"{worst:.2f} px"


def test_ground_truth_file_and_video_agree(clip):
    with open(clip.ground_truth, newline="") as f:
        reader = csv.DictReader(f)
        assert tuple(reader.fieldnames) == GROUND_TRUTH_HEADER
        rows = list(reader)
    assert len(rows) == clip.frames
    cap = cv2.VideoCapture(str(clip.video))
    frames = []
    while True:
        ok, frame = cap.read()
        if not ok:
            break
        frames.append(frame)
    assert len(frames) == clip.frames
    skin = np.array([0.56, 0.68, 0.87]) * 255  # BGR
    for row, frame in zip(rows, frames, strict=True):
        skin_px = int(np.sum(np.linalg.norm(frame.astype(float) - skin, axis=2) < 45))
        if row["present"] == "1":
            assert skin_px > 300, row["frame"]
            for key in ("right_hand_x", "left_hand_y", "head_x"):
                assert 0 <= float(row[key]) < WIDTH
        else:
            assert skin_px == 0 and row["right_hand_x"] == ""


def test_script_covers_the_motions_the_tracker_needs(clip):
    with open(clip.ground_truth, newline="") as f:
        rows = list(csv.DictReader(f))
    segments = {r["segment"] for r in rows}
    assert {
        "wave",
        "point_left",
        "hand_to_face",
        "head_turns",
        "head_nods",
        "hands_cross",
        "away",
    } <= segments
    turns = [float(r["turn_deg"]) for r in rows if r["segment"] == "head_turns"]
    nicks = [float(r["nick_deg"]) for r in rows if r["segment"] == "head_nods"]
    assert max(turns) > 20 and min(turns) < -20 and max(nicks) > 12
    # The person's right hand is on the image's left in this frontal view.
    rest = [r for r in rows if r["segment"] == "rest"][0]
    assert float(rest["right_hand_x"]) < float(rest["head_x"]) < float(rest["left_hand_x"])
