"""Other MJCF humanoids as the avatar: dm_control's CMU and control-suite humanoids with the shipped maps.

Loading (axes, floor, cameras), the IK (reach, limits, body), the simulated body, BVH (against
MuJoCo, in Blender), VMC (against an independent computation), FBA (ids and the arms through the
IK), the browser document, and bad input given to the CLI.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import mujoco
import numpy as np
import pytest
from blender_helpers import blender_import, needs_blender
from bvh_oracle import read_bvh
from cli_helpers import cli_error
from ik_helpers import upper_arm_distance
from scipy.spatial.transform import Rotation

from retarget import cli
from retarget.avatar import load_avatar, load_avatar_model, load_map
from retarget.behaviours.gestures import load_gesture
from retarget.export import bvh_skeleton, write_bvh
from retarget.fba.conversion import (
    FbaMap,
    FbaPoser,
    animation_frames,
    animation_to_poses,
    poses_to_animations,
)
from retarget.ik import HandIK
from retarget.net.vmc import VmcPoser
from retarget.physics import PhysicsStage
from retarget.render import AvatarRenderer, RenderSettings
from retarget.resources import avatar_model_dir
from retarget.web_avatar import avatar_scene_json

REPO = Path(__file__).resolve().parents[1]
SIDES = ("right", "left")
FK_TOLERANCE_M = 2e-3  # IK: a reachable target is reached within this
LIMIT_SLACK = 1e-6  # [rad] the QP solver's feasibility tolerance
N_FK_TARGETS = 300  # seeded, in the default run; 10,000 under the slow marker
FRAMES_PER_TARGET = 40
SLOW_CHUNKS = 4  # the slow sweep as four tests, so that `pytest -n` spreads it over the cores
BVH_FK_TOL_M = 1e-6
BLENDER_TOL_M = 1e-3
ROTATION_TOL = 1e-12
SIM_HAND_CM = 1.5  # the simulated hand follows a slow IK motion within this (median) [cm]
MODELS = ("humanoid_CMU_V2020.xml", "humanoid.xml")


@pytest.fixture(scope="module")
def avatars(dm_control_avatars):
    return {name: load_avatar_model(dm_control_avatars / name) for name in MODELS}


@pytest.fixture(scope="module")
def cmu(avatars):
    return avatars["humanoid_CMU_V2020.xml"]


@pytest.fixture(scope="module")
def suite(avatars):
    return avatars["humanoid.xml"]


# -- loading -----------------------------------------------------------------------------------------


@pytest.mark.parametrize("name", MODELS)
def test_models_are_turned_into_the_world_convention_and_stand_on_the_floor(avatars, name):
    avatar = avatars[name]
    data = avatar.new_data()
    left, right = (avatar.shoulder_position(data, s) for s in ("left", "right"))
    head = data.xpos[avatar.body_id(avatar.map.head.body)]
    assert left[0] > right[0] + 0.2  # x is the avatar's left
    assert head[2] > left[2] + 0.05 and abs(head[0]) < 0.05  # z is up, the head between the shoulders
    foot = data.xpos[avatar.body_id(avatar.map.bones["LeftFoot"])]
    hip = data.xpos[avatar.body_id(avatar.map.bones["LeftUpperLeg"])]
    assert foot[2] < 0.2 < hip[2]
    assert abs(_sole_height(avatar, data)) < 1e-3  # raised or lowered onto the floor
    assert 1.4 < avatar.height_m < 1.8
    if "LeftToes" in avatar.map.bones:  # the toes point forward: -y
        assert data.xpos[avatar.body_id(avatar.map.bones["LeftToes"])][1] < foot[1] - 0.05
    assert not any(avatar.model.jnt_type == mujoco.mjtJoint.mjJNT_FREE)  # the root is fixed
    assert 0.8 < avatar.size_ratio < 1.0


def _sole_height(avatar, data) -> float:
    """The lowest point of the body [m]: rays cast upwards from below, on a grid under the feet."""
    feet = [data.xpos[avatar.body_id(avatar.map.bones[f"{s}Foot"])] for s in ("Left", "Right")]
    lowest, geomid = np.inf, np.zeros(1, dtype=np.int32)
    for foot in feet:
        for dx in np.linspace(-0.12, 0.12, 25):
            for dy in np.linspace(-0.2, 0.2, 41):
                start = np.array([foot[0] + dx, foot[1] + dy, -1.0])
                # flg_static=0: the world's geoms (a floor) are not hit
                dist = mujoco.mj_ray(
                    avatar.model, data, start, np.array([0.0, 0.0, 1.0]), None, 0, -1, geomid
                )
                if dist >= 0:
                    lowest = min(lowest, start[2] + dist)
    return float(lowest)


@pytest.mark.parametrize("name", MODELS)
def test_added_cameras_frame_the_upper_body_and_the_operator_looks_down_at_the_face(avatars, name):
    avatar = avatars[name]
    cameras = [avatar.model.camera(i).name for i in range(avatar.model.ncam)]
    assert {"front", "operator"} <= set(cameras)
    with AvatarRenderer(avatar.model, RenderSettings(width=320, height=240)) as renderer:
        for pose in ("rest", "ready"):
            data = avatar.new_data(avatar.keyframe(pose))
            ids = renderer.render_geom_ids(data, "front")
            head = [avatar.model.geom(g).id for g in avatar.map.head.face_geoms]
            hands = [avatar.model.geom(g).id for s in SIDES for g in avatar.map.arm(s).hand_geoms]
            assert np.isin(ids, head).any(), f"{pose}: no head in the front view"
            for side in SIDES:
                hand = [avatar.model.geom(g).id for g in avatar.map.arm(side).hand_geoms]
                assert np.isin(ids, hand).any(), f"{pose}: no {side} hand in the front view"
            # nothing of the head or hands is cut at the image border
            border = np.concatenate([ids[0], ids[-1], ids[:, 0], ids[:, -1]])
            assert not np.isin(border, head + hands).any(), pose
        face = renderer.render_geom_ids(avatar.new_data(), "operator")
        rows = np.nonzero(np.isin(face, head).any(axis=1))[0]
        assert len(rows) > 10 and rows.mean() < 0.8 * face.shape[0]


def test_mirror_signs_follow_the_hinge_axes(cmu, suite):
    assert cmu.mirror_signs[("rradiusrx", "lradiusrx")] == 1.0  # both flex the elbow
    assert cmu.mirror_signs[("rhumerusry", "lhumerusry")] == -1.0  # about the arm, opposite ways
    assert suite.mirror_signs[("right_elbow", "left_elbow")] == 1.0
    assert suite.mirror_signs[("right_shoulder1", "left_shoulder1")] == -1.0
    rng = np.random.default_rng(9)
    for avatar in (cmu, suite):  # the mirrored right pose puts the left hand at the mirrored place
        rest = avatar.rest_qpos
        centre = np.mean([avatar.shoulder_position(avatar.new_data(), s) for s in SIDES], axis=0)
        for _ in range(20):
            q = rest.copy()
            for (right, left), sign in avatar.mirror_signs.items():
                q[avatar.joint(right).qpos_index] = angle = rng.uniform(-0.6, 0.6)
                q[avatar.joint(left).qpos_index] = sign * angle
            data = avatar.new_data(q)
            r, lft = (avatar.hand_position(data, s) - centre for s in SIDES)
            np.testing.assert_allclose(lft, r * [-1.0, 1.0, 1.0], atol=5e-3, err_msg=avatar.name)


# -- IK --------------------------------------------------------------------------------------------


def _arm_body_pairs(ik: HandIK) -> list[tuple[int, int]]:
    """The (arm geom, body geom) id pairs whose distance :func:`_arm_body_distance` takes."""
    model = ik.arms.model
    body = [model.geom(b).id for b in ik.arms.body_geoms]
    return [(model.geom(a).id, b) for side in SIDES for a in ik.arms.arm_geoms[side] for b in body]


def _arm_body_distance(ik: HandIK, data: mujoco.MjData, pairs: list[tuple[int, int]] | None = None) -> float:
    model, fromto = ik.arms.model, np.zeros(6)
    return min(
        mujoco.mj_geomDistance(model, data, a, b, 0.5, fromto) for a, b in pairs or _arm_body_pairs(ik)
    )


def _fk_targets(ik: HandIK, rng: np.random.Generator, n: int) -> list[dict[str, np.ndarray]]:
    """Hand positions of random in-limit arm poses 2 cm off the body (the upper arms 1 cm), within
    the reach IK pursues."""
    model = ik.arms.model
    data = mujoco.MjData(model)
    lo, hi = model.jnt_range[:, 0], model.jnt_range[:, 1]
    sites = {s: model.site(ik.arms.hand_site[s]).id for s in SIDES}
    out: list[dict[str, np.ndarray]] = []
    pairs = _arm_body_pairs(ik)
    while len(out) < n:
        data.qpos[:] = rng.uniform(lo, hi)
        mujoco.mj_kinematics(model, data)
        if _arm_body_distance(ik, data, pairs) < 0.02 or upper_arm_distance(ik, data) < 0.01:
            continue
        targets = {s: data.site_xpos[sites[s]].copy() for s in SIDES}
        if all(
            np.linalg.norm(targets[s] - ik.shoulder_position(s)) < ik.settings.reach_margin * ik.reach_m[s]
            for s in SIDES
        ):
            out.append(targets)
    return out


def _check_reach_and_limits(avatar, n: int, seed: int | list[int]) -> None:
    ik = HandIK(avatar)
    lo, hi = ik.arms.model.jnt_range[:, 0], ik.arms.model.jnt_range[:, 1]
    worst_error, worst_violation, closest, upper = 0.0, 0.0, np.inf, np.inf
    pairs = _arm_body_pairs(ik)
    for targets in _fk_targets(ik, np.random.default_rng(seed), n):
        for _ in range(FRAMES_PER_TARGET):
            result = ik.solve(targets)
            q = ik.q
            worst_violation = max(worst_violation, float(np.max(lo - q)), float(np.max(q - hi)))
            closest = min(closest, _arm_body_distance(ik, ik.configuration.data, pairs))
            upper = min(upper, upper_arm_distance(ik, ik.configuration.data))
            error = max(float(np.linalg.norm(result.hands[s].position - targets[s])) for s in SIDES)
            if error < FK_TOLERANCE_M:
                break
        worst_error = max(worst_error, error)
    figures = (
        f"{avatar.name}: {n} targets, worst error {worst_error * 1e3:.3f} mm, worst limit excess "
        f"{worst_violation:.2e} rad, closest arm-body distance {closest * 1e3:.2f} mm, upper arm "
        f"{upper * 1e3:.2f} mm"
    )
    print(figures)  # the slow run's figures (pytest -s)
    assert worst_violation <= LIMIT_SLACK, f"joint limit exceeded: {figures}"
    assert closest >= 0.0, f"a forearm or hand entered the body: {figures}"
    assert upper >= 0.0, f"an upper arm entered the body: {figures}"
    assert worst_error < FK_TOLERANCE_M, figures


@pytest.mark.parametrize("name", MODELS)
def test_ik_reaches_random_reachable_targets_within_the_limits(avatars, name):
    _check_reach_and_limits(avatars[name], N_FK_TARGETS, seed=11)


@pytest.mark.slow
@pytest.mark.parametrize("chunk", range(SLOW_CHUNKS))
@pytest.mark.parametrize("name", MODELS)
def test_ik_reaches_ten_thousand_random_targets_within_the_limits(avatars, name, chunk):
    """The 10,000 targets in :data:`SLOW_CHUNKS` seeded runs (parallel test workers share them)."""
    _check_reach_and_limits(avatars[name], 10_000 // SLOW_CHUNKS, seed=[2024, chunk])


def test_an_unreachable_target_is_clamped_to_the_reach_sphere(cmu):
    ik = HandIK(cmu)
    shoulder = ik.shoulder_position("right")
    direction = np.array([-0.6, -0.6, 0.5]) / np.linalg.norm([-0.6, -0.6, 0.5])
    for _ in range(30):
        result = ik.solve({"right": shoulder + 3.0 * direction})
    hand = result.hands["right"]
    np.testing.assert_allclose(
        hand.target, shoulder + ik.settings.reach_margin * ik.reach_m["right"] * direction
    )
    assert np.linalg.norm(hand.position - hand.target) < 5e-3


# -- the simulated body ----------------------------------------------------------------------------


@pytest.mark.parametrize("name", MODELS)
def test_the_simulated_body_follows_the_ik_and_keeps_out_of_itself(avatars, name):
    avatar = avatars[name]
    stage, ik = PhysicsStage(avatar, fps=25.0), HandIK(avatar)
    assert stage.model.nu == len(
        [j for j in avatar.joints if j.fap is None and not j.name.startswith("retarget_")]
    )
    data = avatar.new_data(avatar.keyframe("ready"))
    start = {s: avatar.hand_position(data, s) for s in SIDES}
    for k in range(75):  # 3 s: each hand draws a slow circle in front of the body
        phase = 2 * math.pi * k / 75
        offset = 0.12 * np.array([math.sin(phase), -0.5 * (1 - math.cos(phase)), math.sin(phase)])
        stage.step(ik.solve({s: start[s] + offset for s in SIDES}).qpos)
    report = stage.report()
    assert report["hand_error_cm"]["median"] < SIM_HAND_CM, report["hand_error_cm"]
    assert report["penetration_mm"]["frames_over_tolerance"] == 0


# -- BVH ---------------------------------------------------------------------------------------------


def _random_poses(avatar, n: int, seed: int) -> np.ndarray:
    rng = np.random.default_rng(seed)
    poses = np.tile(avatar.rest_qpos, (n, 1))
    for joint in avatar.joints:
        if np.isfinite(joint.range[0]):
            poses[:, joint.qpos_index] = rng.uniform(*joint.range, size=n)
    return poses


def _mjcf(points_bvh_cm: np.ndarray) -> np.ndarray:
    x, y, z = np.moveaxis(0.01 * np.asarray(points_bvh_cm), -1, 0)
    return np.stack([x, -z, y], axis=-1)


def _joint_points(avatar, skeleton, poses) -> np.ndarray:
    """Where each BVH joint should be: its first hinge's anchor (the body origin for the root)."""
    model, data = avatar.model, mujoco.MjData(avatar.model)
    out = np.zeros((len(poses), len(skeleton.joints), 3))
    for f, q in enumerate(poses):
        data.qpos[:] = q
        mujoco.mj_kinematics(model, data)
        for i, joint in enumerate(skeleton.joints):
            if joint.qpos_indices:
                jnt = int(np.flatnonzero(model.jnt_qposadr == joint.qpos_indices[0])[0])
                out[f, i] = data.xanchor[jnt]
            else:
                out[f, i] = data.xpos[model.body(joint.body).id]
    return out


@pytest.mark.parametrize("name", MODELS)
def test_bvh_of_a_mapped_model_matches_its_kinematics(avatars, name, tmp_path):
    avatar = avatars[name]
    poses = _random_poses(avatar, 12, seed=4)
    motion = read_bvh(write_bvh(avatar, poses, tmp_path / "motion.bvh", fps=30.0))
    skeleton = bvh_skeleton(avatar)
    assert motion.names == skeleton.names and len(set(motion.names)) == len(motion.names)
    positions, _ = motion.forward_kinematics()
    np.testing.assert_allclose(_mjcf(positions), _joint_points(avatar, skeleton, poses), atol=BVH_FK_TOL_M)
    # the carrier joints of a FAP-only head move nothing: not in the skeleton
    assert not any(j.body.startswith("retarget_") for j in skeleton.joints)
    if name == "humanoid.xml":  # the ankle's two hinges turn about two points: two BVH joints
        assert {"right_foot", "right_foot_2"} <= set(motion.names)


@needs_blender
@pytest.mark.parametrize("name", MODELS)
def test_blender_imports_the_bvh_of_a_mapped_model(avatars, name, tmp_path):
    avatar = avatars[name]
    poses = _random_poses(avatar, 6, seed=8)
    path = write_bvh(avatar, poses, tmp_path / "motion.bvh", fps=30.0)
    out = tmp_path / "blender.json"
    dump = blender_import(path, out, [0, 5])
    skeleton = bvh_skeleton(avatar)
    parents = {
        j.name: (skeleton.joints[j.parent].name if j.parent is not None else None) for j in skeleton.joints
    }
    assert {b["name"]: b["parent"] for b in dump["bones"]} == parents
    expected = _joint_points(avatar, skeleton, poses[[0, 5]])
    assert len(dump["frames"]) == 2
    for f, frame in enumerate(dump["frames"]):
        heads = np.array([frame["heads"][j.name] for j in skeleton.joints])
        np.testing.assert_allclose(heads, expected[f], atol=BLENDER_TOL_M)


# -- VMC ---------------------------------------------------------------------------------------------

M = np.array([[-1.0, 0.0, 0.0], [0.0, 0.0, 1.0], [0.0, -1.0, 0.0]])  # MJCF -> Unity, spelt out here


def test_vmc_bones_of_the_cmu_humanoid_turn_from_its_t_pose(cmu):
    """At rest a T-pose model sends identity rotations; otherwise the rotation since rest, relative
    to the parent bone's, in Unity's frame (computed here with matrices)."""
    poser = VmcPoser(cmu)
    for bone in poser.bones(cmu.model.qpos0):
        np.testing.assert_allclose(bone.rotation_xyzw, [0, 0, 0, 1], atol=1e-9, err_msg=bone.name)
    model, data, rest = cmu.model, mujoco.MjData(cmu.model), mujoco.MjData(cmu.model)
    rest.qpos[:] = model.qpos0
    mujoco.mj_kinematics(model, rest)
    bones = cmu.map.bones
    parent_of = {"Hips": None, "Spine": "Hips", "Chest": "Spine", "UpperChest": "Chest", "Neck": "UpperChest"}
    parent_of |= {"Head": "Neck", "LeftShoulder": "UpperChest", "RightShoulder": "UpperChest"}
    for side in ("Left", "Right"):
        parent_of |= {f"{side}UpperArm": f"{side}Shoulder", f"{side}LowerArm": f"{side}UpperArm"}
        parent_of |= {f"{side}Hand": f"{side}LowerArm"}
    worst = 0.0
    for q in _random_poses(cmu, 10, seed=6):
        data.qpos[:] = q
        mujoco.mj_kinematics(model, data)

        def delta(bone):
            b = model.body(bones[bone]).id
            return data.xmat[b].reshape(3, 3) @ rest.xmat[b].reshape(3, 3).T

        for pose in poser.bones(q):
            if pose.name not in parent_of:
                continue
            parent = parent_of[pose.name]
            local = delta(pose.name) if parent is None else delta(parent).T @ delta(pose.name)
            got = Rotation.from_quat(pose.rotation_xyzw).as_matrix()
            worst = max(worst, float(np.abs(got - M @ local @ M.T).max()))
    assert worst < 1e-9


# -- FBA ---------------------------------------------------------------------------------------------


def test_bap_ids_of_the_cmu_map_round_trip(cmu):
    fmap = FbaMap(cmu)
    mapped = {j.name for j in fmap.bap_joints}
    assert {"headrx", "headry", "headrz", "rradiusrx", "lradiusrx", "thoraxrx"} <= mapped
    poses = _random_poses(cmu, 5, seed=2)
    bap, fap = poses_to_animations(cmu, poses, fps=25.0)
    assert set(np.flatnonzero(bap.mask[0]) + 1) == {j.bap for j in fmap.bap_joints}
    fmap_poses = np.array([cmu.rest_qpos for _ in poses])
    for k in range(len(poses)):
        fmap.apply_baps(bap.values[k], bap.mask[k], fmap_poses[k])
    index = [j.qpos_index for j in fmap.bap_joints]
    np.testing.assert_allclose(fmap_poses[:, index], poses[:, index], atol=1e-5)  # 1e-5 rad BAP steps
    # head rotation FAPs are the sum of the neck and head joints
    yaw = sum(poses[:, cmu.joint(n).qpos_index] for n in ("lowerneckry", "upperneckry", "headry"))
    np.testing.assert_allclose(fap.values[:, 48] * 1e-5, yaw, atol=1e-5)


def test_a_stream_moves_a_mapped_avatars_arms_frame_by_frame(cmu):
    """`play` and `gesture` pose frame by frame (FbaPoser): the CMU shoulders (no BAP ids) move
    there too, and the frames equal the whole-file conversion's."""
    bap = read_first(load_gesture("greeting", avatar=cmu).files, "bap")
    poser = FbaPoser(cmu)
    streamed = np.array([poser.pose(**frame) for frame in animation_frames(bap, None)])
    whole, _ = animation_to_poses(cmu, bap=bap)
    np.testing.assert_array_equal(streamed, whole)
    shoulder = [j.qpos_index for j in cmu.arm_joints("right") if j.bap is None]
    assert shoulder and np.ptp(streamed[:, shoulder], axis=0).max() > 0.3


@pytest.mark.parametrize("name", MODELS)
def test_a_gesture_moves_a_mapped_avatars_arms_through_the_ik(avatars, name):
    """The shoulders carry no BAP ids: the arm follows the shipped avatar's hand, scaled, via the IK."""
    avatar, shipped = avatars[name], load_avatar()
    gesture = load_gesture("greeting", avatar=avatar)
    ours, _ = animation_to_poses(shipped, bap=read_first(gesture.files, "bap"))
    poses, _ = animation_to_poses(avatar, bap=read_first(gesture.files, "bap"))
    errors, travel = [], []
    data, ref = avatar.new_data(), shipped.new_data()
    start = None
    for q, q_ref in zip(poses[10:], ours[10:], strict=True):
        data.qpos[:] = q
        mujoco.mj_kinematics(avatar.model, data)
        ref.qpos[:] = q_ref
        mujoco.mj_kinematics(shipped.model, ref)
        wanted = avatar.shoulder_position(avatar.new_data(), "right") + avatar.size_ratio * (
            shipped.hand_position(ref, "right") - shipped.shoulder_position(ref, "right")
        )
        errors.append(np.linalg.norm(avatar.hand_position(data, "right") - wanted))
        hand = avatar.hand_position(data, "right")
        start = hand if start is None else start
        travel.append(np.linalg.norm(hand - start))
    assert np.median(errors) < 0.01 and max(travel) > 0.2  # the hand waves, where the shipped one does


def test_a_gesture_animates_the_arms_that_follow_the_shipped_hands(avatars):
    """The arms without BAP ids are the gesture's where the shipped avatar's arm is (the mixer lets
    a gesture move only its animated joints). The suite humanoid has no BAP id at all: the gesture
    used to be refused as animating no joint."""
    for name in MODELS:
        avatar = avatars[name]
        for gesture_name in ("point_left", "greeting"):
            gesture = load_gesture(gesture_name, avatar=avatar)
            for side in SIDES:
                arm = [j.qpos_index for j in avatar.arm_joints(side)]
                assert gesture.animated[arm].all(), (name, gesture_name, side)


def read_first(files, kind):
    from retarget.fba import read_fba

    return next(a for a in (read_fba(f) for f in files) if a.kind == kind)


def test_the_browser_document_of_a_mapped_avatar(suite):
    doc = json.loads(avatar_scene_json(suite))
    assert doc["nq"] == suite.model.nq and {j["type"] for j in doc["joints"]} == {"hinge"}
    assert {h["joint"] for h in doc["map"]["head"]} == {"retarget_head_turn", "retarget_head_nick"}


# -- the demo --------------------------------------------------------------------------------------

DEMO_HAND_CM = 4.0  # median hand error against the synthetic clip's truth, scaled to the model [cm]
VIDEO_MOVED_LEVEL = 25.0  # mean |difference| [0-255] where the model's body came or went between frames
VIDEO_STILL_LEVEL = 3.0  # median |difference| of the pixels the body covers in neither frame


@pytest.mark.slow  # a whole demo with its video per model (10-13 s each)
@pytest.mark.parametrize("name", MODELS)
def test_the_demo_drives_a_mapped_model_and_its_video_shows_it(avatars, name, tmp_path, synthetic_clip):
    """``retarget demo --avatar MODEL.xml``: the hands within 4 cm (median) of the operator's, scaled
    to the model; ``avatar.mp4`` shows the model where MuJoCo puts it (a segmentation render of the
    same poses says which pixels it covers)."""
    from retarget.demo import run_demo

    avatar = avatars[name]
    report = run_demo(tmp_path, clip=synthetic_clip, render=True, avatar=avatar)
    for side, (median, _) in report.hand_error_cm.items():
        assert median < DEMO_HAND_CM, (
            f"{side}: {report.hand_error_cm} by segment {report.segment_hand_error_cm}"
        )
    poses = report.result.poses
    hands = np.array([avatar.hand_position(avatar.new_data(q), "right") for q in poses])
    first = 0
    moved = int(np.argmax(np.linalg.norm(hands - hands[first], axis=1)))
    assert np.linalg.norm(hands[moved] - hands[first]) > 0.2  # the arm moved [m]
    frames = _video_frames(tmp_path / "avatar.mp4", [first, moved])
    height, width = frames[0].shape[:2]
    with AvatarRenderer(avatar.model, RenderSettings(width=width, height=height)) as renderer:
        ids = [renderer.render_geom_ids(avatar.new_data(poses[k]), "front") for k in (first, moved)]
    # the body's geoms, not the world's (a floor) nor the background (-1)
    masks = [(i >= 0) & (avatar.model.geom_bodyid[np.maximum(i, 0)] > 0) for i in ids]
    diff = np.abs(frames[0].astype(np.float64) - frames[1]).mean(axis=2)
    came_or_went = masks[0] ^ masks[1]
    neither = ~(masks[0] | masks[1])
    assert came_or_went.sum() > 500, "the body covers the same pixels in both frames"
    assert diff[came_or_went].mean() > VIDEO_MOVED_LEVEL, diff[came_or_went].mean()
    assert np.median(diff[neither]) < VIDEO_STILL_LEVEL, np.median(diff[neither])
    if avatar.map.head.fap_only:  # the suite humanoid: its head cannot turn; the FAP file carries it
        from retarget.fba import read_fba

        head = avatar.body_id(avatar.map.head.body)
        turns = [avatar.new_data(q).xmat[head] for q in poses[:: max(1, len(poses) // 20)]]
        np.testing.assert_allclose(turns, np.broadcast_to(turns[0], np.shape(turns)), atol=1e-9)
        yaw_deg = np.degrees(read_fba(tmp_path / "animation.fap").values[:, 48] * 1e-5)  # FAP 49, yaw
        assert np.ptp(yaw_deg) > 20.0, np.ptp(yaw_deg)


def _video_frames(path: Path, indices: list[int]) -> list[np.ndarray]:
    import cv2

    capture = cv2.VideoCapture(str(path))
    frames, k = {}, 0
    try:
        while len(frames) < len(set(indices)):
            ok, frame = capture.read()
            assert ok, f"{path} ends at frame {k}; wanted {indices}"
            if k in indices:
                frames[k] = frame
            k += 1
    finally:
        capture.release()
    return [frames[k] for k in indices]


# -- bad input -------------------------------------------------------------------------------------


def _map_text(dm_control_avatars, edit) -> str:
    path = avatar_model_dir() / "maps" / "humanoid_CMU_V2020.toml"
    return edit(path.read_text())


@pytest.mark.parametrize(
    ("edit", "message"),
    [
        (
            lambda t: t.replace('"headrx"]', '"head_nod"]', 1),
            r"joint 'head_nod' does not exist; joints in the model: \[",
        ),
        (
            lambda t: t.replace('hand_body = "rhand"', 'hand_site = "rpalm"'),
            r"site 'rpalm' does not exist; sites",
        ),
        # the elbow alone moves the hand point on a circle; the forearm twist (rwristry) turns it
        # about its own axis, on which the hand point lies: one direction
        (
            lambda t: t.replace('"rhumerusrz", "rhumerusry", "rhumerusrx", ', "").replace(
                ', "rhandrz", "rhandrx"', ""
            ),
            r"\['rradiusrx', 'rwristry'\] cannot reach: its joints move the hand in 1 direction\(s\) only",
        ),
        # the elbow and the wrist's flexion, about parallel axes: a planar chain, two directions
        (
            lambda t: t.replace('"rhumerusrz", "rhumerusry", "rhumerusrx", ', "").replace(
                '"rwristry", "rhandrz", ', ""
            ),
            r"\['rradiusrx', 'rhandrx'\] cannot reach: its joints move the hand in 2 direction\(s\) only",
        ),
        (
            lambda t: t.replace('"lhumerusrz", "lhumerusry"', '"lhumerusry", "lhumerusrz"'),
            r"hinge axes of 'rhumerusrz' .* and 'lhumerusry' .* make the mirror ambiguous",
        ),
        (
            lambda t: t.replace('"lradiusrx", "lwristry"', '"lradiusrx", "rwristry"'),
            r"'rwristry' does not move the hand",
        ),
        (
            lambda t: t.replace('turn = ["headry"]', 'turn = ["headrx"]'),
            r"a positive turn must turn the head to its own left",
        ),
    ],
)
def test_a_map_that_does_not_fit_the_model_is_one_line(dm_control_avatars, tmp_path, edit, message):
    bad = tmp_path / "bad.toml"
    bad.write_text(_map_text(dm_control_avatars, edit))
    model = dm_control_avatars / "humanoid_CMU_V2020.xml"
    greeting = str(REPO / "src/retarget/gestures/greeting.bap")
    argv = [
        "play",
        greeting,
        "--avatar",
        str(model),
        "--avatar-map",
        str(bad),
        "--out",
        str(tmp_path / "x.mp4"),
    ]
    err = cli_error(*argv, pattern=message)
    assert err.startswith("retarget: error: "), err


def test_a_model_that_does_not_compile_is_one_line(tmp_path):
    broken = tmp_path / "broken.xml"
    broken.write_text("<mujoco><worldbody><body name='a'><geom type='sphere'/></worldbody></mujoco>")
    humanoid_map = str(avatar_model_dir() / "maps" / "humanoid.toml")
    err = cli_error("gesture", "greeting", "--avatar", str(broken), "--avatar-map", humanoid_map)
    assert "cannot read the avatar model" in err and "broken.xml" in err
    err = cli_error("gesture", "greeting", "--avatar", str(tmp_path / "absent.xml"))
    assert "avatar model not found" in err
    err = cli_error("gesture", "greeting", "--avatar-map", str(tmp_path / "m.toml"))
    assert "--avatar-map MAP.toml needs --avatar MODEL.xml" in err


def test_a_model_without_a_shipped_map_points_at_avatar_check(tmp_path, dm_control_avatars):
    copy = tmp_path / "my_humanoid.xml"
    copy.write_text((dm_control_avatars / "humanoid_CMU_V2020.xml").read_text())
    err = cli_error("gesture", "greeting", "--avatar", str(copy))
    assert "no avatar map for my_humanoid.xml" in err and "retarget avatar check" in err


# -- retarget avatar check -------------------------------------------------------------------------


@pytest.mark.parametrize("name", [*MODELS, "avatar.xml"])
def test_avatar_check_proposes_a_map_that_loads(dm_control_avatars, tmp_path, capsys, name):
    model = avatar_model_dir() / name if name == "avatar.xml" else dm_control_avatars / name
    out = tmp_path / "proposed.toml"
    assert cli.main(["avatar", "check", str(model), "--out", str(out)]) == 0
    printed = capsys.readouterr().out
    assert "the map loads" in printed
    proposal = load_map(out)
    shipped = load_map(avatar_model_dir() / "maps" / name.replace(".xml", ".toml"))
    for side in ("right", "left"):
        assert proposal.arm(side).joints == shipped.arm(side).joints, side
        assert proposal.arm(side).shoulder == shipped.arm(side).shoulder
    assert (proposal.up, proposal.forward) == (shipped.up, shipped.forward)
    assert proposal.head.fap_only == shipped.head.fap_only
    if not shipped.head.fap_only:
        assert (proposal.head.turn, proposal.head.nick) == (shipped.head.turn, shipped.head.nick)
    load_avatar_model(model, out)


def test_avatar_check_says_what_it_could_not_find(tmp_path, capsys):
    model = tmp_path / "pendulum.xml"
    model.write_text(
        "<mujoco><worldbody><body name='stick'><joint name='swing' type='hinge'/>"
        "<geom type='capsule' size='0.02' fromto='0 0 0 0 0 -1'/></body></worldbody></mujoco>"
    )
    out = tmp_path / "pendulum.toml"
    assert cli.main(["avatar", "check", str(model), "--out", str(out)]) == 1
    printed = capsys.readouterr().out
    assert "not found: the right arm" in printed and "not found: the head" in printed
    assert out.read_text().startswith("# Avatar map proposed")
