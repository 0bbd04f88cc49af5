"""``--bvh-skeleton``: the avatar's motion written on the shared real skeletons of ../shared/data/bvh.

Each file's output is read back with the tests' own BVH reader (``tests/bvh_oracle.py``, independent
of the package's reader and writer) and checked against the avatar's MuJoCo bodies: the same joint
names, hierarchy, offsets and channels as the given file; the elbow and wrist, relative to the
shoulder and scaled by the ratio of the arm lengths, where the avatar's are; Blender imports it.

One scale cannot put both the elbow and the wrist of an arm with other proportions (upper arm over
forearm) on the avatar's: the elbow then stays ``|L1_skeleton / s - L1_avatar|`` off in every pose
(its distance from the shoulder is fixed), and the retargeting splits that between the two joints
(a least-squares fit). The tolerance is 2 cm beyond that floor, which is 0.5-3.6 cm here for the
shipped avatar (Mixamo's forearm is the longest, relative to its upper arm).
"""

from __future__ import annotations

from pathlib import Path

import mujoco
import numpy as np
import numpy.typing as npt
import pytest
from blender_helpers import blender_import, needs_blender
from bvh_oracle import BvhMotion, read_bvh
from cli_helpers import cli_error

from retarget.avatar import Avatar, load_avatar, load_avatar_model
from retarget.behaviours.gestures import load_gesture
from retarget.export.bvh_target import read_target_skeleton
from retarget.fba import read_fba
from retarget.fba.conversion import animation_to_poses

pytestmark = pytest.mark.shared

REPO = Path(__file__).resolve().parents[1]
FOLLOW_TOL_M = 0.02  # the elbow and wrist follow the avatar's within this, beyond the proportion floor
BLENDER_TOL = 1e-3  # [file unit x 0.01] Blender's float32 pose bones vs the oracle's forward kinematics
FRAME_STEP = 3  # every third frame of two gestures: 43 poses

#: Per shared file: (hips, neck, the upper arm, forearm and hand joints with {side} for Left/Right),
#: spelt out here rather than taken from the package's name tables.
SKELETONS = {
    "test_freebvh.bvh": (
        "mixamorig:Hips", "mixamorig:Neck", "mixamorig:{S}Arm mixamorig:{S}ForeArm mixamorig:{S}Hand",
    ),
    "test_mocapbank.bvh": ("Hips", "Neck", "{S}Shoulder {S}Elbow {S}Wrist"),
    "cmu_walk.bvh": ("hip", "neck", "{s}Shldr {s}ForeArm {s}Hand"),
    "SL_Avatar_Tpose.bvh": ("hip", "neck", "{s}Shldr {s}ForeArm {s}Hand"),
    **{
        name: ("Hips", "Neck", "UpperArm_{L} LowerArm_{L} Hand_{L}")
        for name in (
            "dataset-1_bye_normal_001.bvh",
            "dataset-1_call_normal_001.bvh",
            "dataset-1_guide_normal_001.bvh",
            "dataset-2_wave-both-hands_normal_008.bvh",
            "dataset-2_wave-right-hand_normal_015.bvh",
        )
    },
}  # fmt: skip
#: One file per naming convention and channel layout, for the Blender import (the five Bandai files
#: have one layout: 22 joints with 6 channels each, their offsets differ).
BLENDER_FILES = (
    "test_freebvh.bvh",
    "test_mocapbank.bvh",
    "cmu_walk.bvh",
    "SL_Avatar_Tpose.bvh",
    "dataset-2_wave-both-hands_normal_008.bvh",
)
SIDES = ("Left", "Right")


def _arm_joints(name: str, side: str) -> list[str]:
    return SKELETONS[name][2].format(S=side, s=side[0].lower(), L=side[0]).split()


def _gesture_poses(
    avatar: Avatar, gestures: tuple[str, ...] = ("greeting", "point_left")
) -> npt.NDArray[np.float64]:
    poses = []
    for gesture in gestures:
        files = load_gesture(gesture, avatar=avatar).files
        bap = next(a for a in (read_fba(f) for f in files) if a.kind == "bap")
        poses.append(animation_to_poses(avatar, bap=bap)[0][::FRAME_STEP])
    return np.concatenate(poses)


@pytest.fixture(scope="module")
def shipped():
    avatar = load_avatar()
    return avatar, _gesture_poses(avatar)


@pytest.fixture(scope="module")
def cmu(dm_control_avatars):
    avatar = load_avatar_model(dm_control_avatars / "humanoid_CMU_V2020.xml")
    return avatar, _gesture_poses(avatar, ("greeting",))


def _skeleton_file(shared_data: Path, name: str) -> Path:
    path = shared_data / "bvh" / name
    if not path.is_file():
        pytest.skip(f"{name} is not in {path.parent}")
    return path


def _body_frame(up: npt.NDArray[np.float64], left: npt.NDArray[np.float64]) -> npt.NDArray[np.float64]:
    """(left, up, forward) as columns, from an up and a roughly-left vector."""
    up = up / np.linalg.norm(up)
    left = left - (left @ up) * up
    left = left / np.linalg.norm(left)
    return np.column_stack([left, up, np.cross(left, up)])


def _avatar_points(
    avatar: Avatar, poses: npt.NDArray[np.float64], bones: list[str]
) -> npt.NDArray[np.float64]:
    """(n, len(bones), 3) world positions [m] of the map's bone bodies, by MuJoCo."""
    model, data = avatar.model, mujoco.MjData(avatar.model)
    ids = [avatar.body_id(avatar.map.bones[b]) for b in bones]
    out = np.zeros((len(poses), len(ids), 3))
    for k, q in enumerate(poses):
        data.qpos[:] = q
        mujoco.mj_kinematics(model, data)
        out[k] = data.xpos[ids]
    return out


def following_errors(
    avatar: Avatar, poses: npt.NDArray[np.float64], motion: BvhMotion, name: str
) -> dict[str, tuple[float, float, float]]:
    """Per side, (max elbow error, max wrist error, proportion floor) [m] over the frames.

    The skeleton's elbow and wrist offsets from its shoulder, divided by ``s`` (its arm length over
    the avatar's), against the avatar's, turned by the rotation between the two bodies' (left, up,
    forward) frames in the first frame.
    """
    bones = [f"{side}{b}" for side in SIDES for b in ("UpperArm", "LowerArm", "Hand")] + ["Hips", "Neck"]
    ours = _avatar_points(avatar, poses, bones)
    positions, _ = motion.forward_kinematics()
    index = {joint: i for i, joint in enumerate(motion.names)}
    arms = [index[j] for side in SIDES for j in _arm_joints(name, side)]
    theirs = positions[:, arms]
    hips, neck = index[SKELETONS[name][0]], index[SKELETONS[name][1]]
    frame_bvh = _body_frame(positions[0, neck] - positions[0, hips], theirs[0, 0] - theirs[0, 3])
    frame_avatar = _body_frame(ours[0, 7] - ours[0, 6], ours[0, 0] - ours[0, 3])
    to_bvh = frame_bvh @ frame_avatar.T
    out = {}
    for k, side in enumerate(SIDES):
        a, b = ours[:, 3 * k : 3 * k + 3], theirs[:, 3 * k : 3 * k + 3]
        upper_a, fore_a = np.linalg.norm(a[0, 1] - a[0, 0]), np.linalg.norm(a[0, 2] - a[0, 1])
        upper_b, fore_b = np.linalg.norm(b[0, 1] - b[0, 0]), np.linalg.norm(b[0, 2] - b[0, 1])
        s = (upper_b + fore_b) / (upper_a + fore_a)
        errors = [
            float(np.max(np.linalg.norm((b[:, j] - b[:, 0]) / s - (a[:, j] - a[:, 0]) @ to_bvh.T, axis=1)))
            for j in (1, 2)
        ]
        out[side] = (errors[0], errors[1], float(abs(upper_b / s - upper_a)))
    return out


def _check_hierarchy(source: BvhMotion, written: BvhMotion, n_frames: int) -> None:
    assert written.names == source.names
    for ours, theirs in zip(written.joints, source.joints, strict=True):
        assert (ours.parent, ours.channels) == (theirs.parent, theirs.channels), ours.name
        np.testing.assert_allclose(ours.offset, theirs.offset, atol=1e-6, err_msg=ours.name)
        assert (ours.end_site is None) == (theirs.end_site is None), ours.name
        if ours.end_site is not None:
            np.testing.assert_allclose(ours.end_site, theirs.end_site, atol=1e-6, err_msg=ours.name)
    assert written.n_frames == n_frames


@pytest.mark.parametrize("name", list(SKELETONS))
def test_the_shipped_avatars_motion_on_each_shared_skeleton(shared_data, shipped, tmp_path, name):
    avatar, poses = shipped
    path = _skeleton_file(shared_data, name)
    out = read_target_skeleton(path).write(avatar, poses, tmp_path / "animation.bvh", fps=25.0)
    written = read_bvh(out)
    _check_hierarchy(read_bvh(path), written, len(poses))
    assert written.fps == pytest.approx(25.0)
    for side, (elbow, wrist, floor) in following_errors(avatar, poses, written, name).items():
        assert elbow <= floor + FOLLOW_TOL_M, f"{side} elbow {elbow * 100:.2f} cm (floor {floor * 100:.2f})"
        assert wrist <= floor + FOLLOW_TOL_M, f"{side} wrist {wrist * 100:.2f} cm (floor {floor * 100:.2f})"


@pytest.mark.parametrize("name", ["test_freebvh.bvh", "dataset-2_wave-both-hands_normal_008.bvh"])
def test_a_mapped_models_motion_on_a_shared_skeleton(shared_data, cmu, tmp_path, name):
    """The CMU humanoid's arms (driven through the IK from the gestures) on Mixamo and Bandai."""
    avatar, poses = cmu
    path = _skeleton_file(shared_data, name)
    written = read_bvh(read_target_skeleton(path).write(avatar, poses, tmp_path / "animation.bvh", fps=25.0))
    _check_hierarchy(read_bvh(path), written, len(poses))
    for side, (elbow, wrist, floor) in following_errors(avatar, poses, written, name).items():
        assert max(elbow, wrist) <= floor + FOLLOW_TOL_M, (side, elbow, wrist, floor)


def test_the_motion_is_not_the_reference_pose(shared_data, shipped, tmp_path):
    """The arm joints' channels change over the gesture (a file that kept the reference would
    fail only where the avatar's arm happens to be near it)."""
    avatar, poses = shipped
    name = "test_freebvh.bvh"
    written = read_bvh(
        read_target_skeleton(_skeleton_file(shared_data, name)).write(
            avatar, poses, tmp_path / "a.bvh", fps=25.0
        )
    )
    forearm = written.channel_values(_arm_joints(name, "Right")[1])
    assert np.ptp(forearm, axis=0).max() > 30.0  # [deg]


@needs_blender
@pytest.mark.parametrize("name", BLENDER_FILES)
def test_blender_imports_the_motion_on_each_shared_skeleton(shared_data, shipped, tmp_path, name):
    """Blender's importer (default axes: BVH (X, Y, Z) -> Blender (X, -Z, Y)) makes the same bones and
    puts their heads where the oracle's forward kinematics does."""
    avatar, poses = shipped
    path = read_target_skeleton(_skeleton_file(shared_data, name)).write(
        avatar, poses, tmp_path / "animation.bvh", fps=25.0
    )
    frames = [0, len(poses) // 2, len(poses) - 1]
    out = tmp_path / "blender.json"
    dump = blender_import(path, out, frames)
    motion = read_bvh(path)
    parents = {
        j.name: (motion.joints[j.parent].name if j.parent is not None else None) for j in motion.joints
    }
    assert {b["name"]: b["parent"] for b in dump["bones"]} == parents
    positions, _ = motion.forward_kinematics()
    to_blender = 0.01 * np.array([[1.0, 0.0, 0.0], [0.0, 0.0, -1.0], [0.0, 1.0, 0.0]])
    for f, frame in zip(frames, dump["frames"], strict=True):
        heads = np.array([frame["heads"][joint] for joint in motion.names])
        np.testing.assert_allclose(heads, positions[f] @ to_blender.T, atol=BLENDER_TOL, err_msg=f"frame {f}")


# -- bad input ---------------------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("text", "message"),
    [
        (
            "HIERARCHY\nROOT Hips\n{\n  OFFSET 0 0 0\n",
            r"bad\.bvh:4: the file ends where CHANNELS of Hips was expected",
        ),
        (
            "HIERARCHY\nROOT Hips\n{\nOFFSET 0 0 0\nCHANNELS 3 Xrotation Yrotation Zrotation\n}\n"
            "MOTION\nFrames: 1\nFrame Time: 0.04\n0 0 0\n",
            r"not recognised as \[.*Mixamo.*\]; .*--bvh-skeleton-map",
        ),
        ("not a bvh file\n", r"bad\.bvh.*expected 'HIERARCHY'"),
    ],
)
def test_a_bad_bvh_skeleton_is_one_line(tmp_path, text, message):
    bad = tmp_path / "bad.bvh"
    bad.write_text(text)
    absent = str(tmp_path / "absent.mp4")
    err = cli_error("run", absent, "--bvh-skeleton", str(bad), "--out", str(tmp_path / "o"), pattern=message)
    assert err.startswith("retarget: error: "), err
    err = cli_error("run", absent, "--bvh-skeleton", str(tmp_path / "none.bvh"))
    assert "none.bvh" in err and "cannot read" in err


def test_a_skeleton_whose_positions_overflow_is_one_line(shared_data, tmp_path):
    """Finite OFFSETs that add up past the float range (1e308 on every joint)."""
    import re

    lines = _skeleton_file(shared_data, "SL_Avatar_Tpose.bvh").read_text().splitlines()
    lines = [re.sub(r"OFFSET\s.*", "OFFSET 1e308 1e308 1e308", line) for line in lines]
    bad = tmp_path / "huge.bvh"
    bad.write_text("\n".join(lines) + "\n")
    err = cli_error("run", str(tmp_path / "absent.mp4"), "--bvh-skeleton", str(bad))
    assert "huge.bvh: its joint positions overflow" in err, err
