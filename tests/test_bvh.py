"""BVH export: read back by the independent parser, FK against MuJoCo, angles against BAPs, Euler
continuity, the real BVH files of ../shared/data/bvh, malformed files, and Blender's importer."""

from __future__ import annotations

import math
import os
import stat
import time
from pathlib import Path

import mujoco
import numpy as np
import pytest
from blender_helpers import blender_import, needs_blender
from bvh_oracle import parse_bvh, read_bvh
from scipy.spatial.transform import Rotation

from retarget.avatar import load_avatar
from retarget.exceptions import RetargetError
from retarget.export import (
    ROTATION_ORDERS,
    BvhError,
    BvhFormatError,
    bvh_skeleton,
    euler_angles_deg,
    write_bvh,
)
from retarget.fba.conversion import FbaMap

REPO = Path(__file__).resolve().parents[1]

FK_TOL_M = 1e-6  # BVH forward kinematics vs MuJoCo body positions
BLENDER_TOL_M = 1e-3  # Blender's pose bones (float32) vs MuJoCo
ROTATION_TOL = 1e-7  # matrix entries, after 6-decimal degrees in the file
BAP_TOL_DEG = math.degrees(0.5e-5) + 1e-5  # BAP rounding (1e-5 rad) + the file's 6 decimals
MAX_STEP_DEG = 20.0  # largest change of a channel between frames of a slow sweep
FPS = 30.0

EXPECTED_JOINTS = {  # BVH joint -> (MuJoCo body, BVH parent)
    "HumanoidRoot": ("sacrum", None),
    "vl3": ("l3", "HumanoidRoot"),
    "vt6": ("t6", "vl3"),
    "vc4": ("c4", "vt6"),
    "skullbase": ("skull", "vc4"),
    "r_sternoclavicular": ("r_clavicle", "vt6"),
    "r_shoulder": ("r_upperarm", "r_sternoclavicular"),
    "r_elbow": ("r_forearm", "r_shoulder"),
    "r_wrist": ("r_hand", "r_elbow"),
    "l_sternoclavicular": ("l_clavicle", "vt6"),
    "l_shoulder": ("l_upperarm", "l_sternoclavicular"),
    "l_elbow": ("l_forearm", "l_shoulder"),
    "l_wrist": ("l_hand", "l_elbow"),
}


@pytest.fixture(scope="module")
def avatar():
    return load_avatar()


def random_poses(avatar, n: int, seed: int) -> np.ndarray:
    lo, hi = avatar.lower_upper()
    return np.random.default_rng(seed).uniform(lo, hi, size=(n, avatar.model.nq))


def to_mjcf_m(points_bvh: np.ndarray, unit: str) -> np.ndarray:
    """BVH (X, Y, Z) = MJCF (x, z, -y) in ``unit`` -> MJCF world [m] (spelt out, not the module's)."""
    scale = {"cm": 0.01, "m": 1.0}[unit]
    x, y, z = np.moveaxis(np.asarray(points_bvh), -1, 0)
    return scale * np.stack([x, -z, y], axis=-1)


def axis_rotation(axis: int, angles_rad: np.ndarray) -> np.ndarray:
    """(n, 3, 3) rotations about coordinate axis 0 (X), 1 (Y) or 2 (Z)."""
    return Rotation.from_euler("XYZ"[axis], np.asarray(angles_rad)[..., None]).as_matrix()


def mjcf_axis_to_bvh(axis: np.ndarray) -> np.ndarray:
    return np.array([axis[0], axis[2], -axis[1]])


def axis_angle(axis: np.ndarray, angle_rad: float) -> np.ndarray:
    axis = axis / np.linalg.norm(axis)
    k = np.array([[0, -axis[2], axis[1]], [axis[2], 0, -axis[0]], [-axis[1], axis[0], 0]])
    return np.eye(3) + math.sin(angle_rad) * k + (1 - math.cos(angle_rad)) * k @ k


def mujoco_bodies(avatar, poses: np.ndarray, bodies: list[str]) -> tuple[np.ndarray, np.ndarray]:
    """(n, len(bodies), 3) world positions [m] and (n, len(bodies), 3, 3) rotations from MuJoCo."""
    model = avatar.model
    data = mujoco.MjData(model)
    ids = [model.body(b).id for b in bodies]
    pos = np.empty((len(poses), len(ids), 3))
    rot = np.empty((len(poses), len(ids), 3, 3))
    for f, q in enumerate(poses):
        data.qpos[:] = q
        mujoco.mj_kinematics(model, data)
        pos[f] = data.xpos[ids]
        rot[f] = data.xmat[ids].reshape(-1, 3, 3)
    return pos, rot


def write_and_read(avatar, poses, tmp_path, **options):
    path = write_bvh(avatar, poses, tmp_path / "motion.bvh", fps=FPS, **options)
    return path, read_bvh(path)


def single_joint_pose(avatar, joint: str, angle_deg: float) -> np.ndarray:
    q = avatar.rest_qpos
    q[avatar.joint(joint).qpos_index] = math.radians(angle_deg)
    return q


def sweep(avatar, joint: str, n: int = 240, base: dict[str, float] | None = None) -> np.ndarray:
    """A slow sweep of ``joint`` from its lower to its upper limit (other joints at ``base`` [deg])."""
    q = avatar.rest_qpos
    for name, deg in (base or {}).items():
        q[avatar.joint(name).qpos_index] = math.radians(deg)
    spec = avatar.joint(joint)
    poses = np.tile(q, (n, 1))
    poses[:, spec.qpos_index] = np.linspace(*spec.range, n)
    return poses


# -- hierarchy --------------------------------------------------------------------------------------


def test_hierarchy_reads_back(avatar, tmp_path):
    poses = random_poses(avatar, 7, seed=1)
    path, motion = write_and_read(avatar, poses, tmp_path)
    assert motion.names == tuple(EXPECTED_JOINTS)
    assert len(motion.joints) == 13
    for joint in motion.joints:
        parent = None if joint.parent is None else motion.joints[joint.parent].name
        assert parent == EXPECTED_JOINTS[joint.name][1], joint.name
    assert motion.n_frames == 7
    assert motion.frame_time == pytest.approx(1 / FPS, rel=1e-9)
    assert motion.joints[0].channels == (
        "Xposition",
        "Yposition",
        "Zposition",
        "Xrotation",
        "Yrotation",
        "Zrotation",
    )
    assert all(j.channels == ("Xrotation", "Yrotation", "Zrotation") for j in motion.joints[1:])
    assert np.all(motion.joints[0].offset == 0.0)
    assert {j.name for j in motion.joints if j.end_site is not None} == {"skullbase", "r_wrist", "l_wrist"}
    # the pelvis is fixed: constant root position (its world position in cm) and no root rotation
    root = motion.channel_values("HumanoidRoot")
    sacrum_z = avatar.new_data().xpos[avatar.model.body("sacrum").id][2]
    np.testing.assert_allclose(root[:, :3], np.tile([0.0, 100 * sacrum_z, 0.0], (7, 1)), atol=1e-6)
    np.testing.assert_allclose(root[:, 3:], 0.0, atol=1e-6)
    assert stat.S_IMODE(os.stat(path).st_mode) == 0o644


def test_hierarchy_follows_the_mujoco_body_tree(avatar):
    skeleton = bvh_skeleton(avatar)
    model = avatar.model
    for joint in skeleton.joints:
        assert joint.body == EXPECTED_JOINTS[joint.name][0]
        if joint.parent is not None:  # no body is folded: the BVH parent is the MuJoCo parent body
            assert (
                skeleton.joints[joint.parent].body == model.body(int(model.body(joint.body).parentid[0])).name
            )
    face = {"jaw", "r_eyeball", "l_eyeball", "upper_lip", "lower_lip", "r_cornerlip", "r_upper_eyelid"}
    assert not face & {j.body for j in skeleton.joints}
    with pytest.raises(BvhError, match="'jaw' is not in the BVH skeleton"):
        skeleton.joint_for_body("jaw")


def test_end_sites_are_at_the_fingertips_and_the_head_top(avatar):
    skeleton = bvh_skeleton(avatar, unit="m")
    data = avatar.new_data()
    for side in ("r", "l"):
        wrist = skeleton.joint_for_body(f"{side}_hand")
        tip = to_mjcf_m(wrist.end_site, "m")
        palm = avatar.site_position(data, f"{side}_hand") - data.xpos[avatar.model.body(f"{side}_hand").id]
        # on the wrist -> palm-centre line, beyond the palm, about one hand length (0.108 H) away
        np.testing.assert_allclose(np.cross(tip, palm), 0.0, atol=1e-12)
        assert tip @ palm > 0 and np.linalg.norm(tip) > 2 * np.linalg.norm(palm)
        assert np.linalg.norm(tip) == pytest.approx(0.108 * avatar.height_m, abs=0.01)
    head_top = to_mjcf_m(skeleton.joint_for_body("skull").end_site, "m")
    np.testing.assert_allclose(head_top[:2], 0.0, atol=1e-12)
    skull_z = data.xpos[avatar.model.body("skull").id][2]
    assert skull_z + head_top[2] == pytest.approx(avatar.height_m, abs=0.03)


# -- forward kinematics against MuJoCo ------------------------------------------------------------


@pytest.mark.parametrize(
    ("unit", "order"), [("cm", order) for order in ROTATION_ORDERS] + [("m", "XYZ"), ("m", "ZXY")]
)
def test_bvh_forward_kinematics_matches_mujoco(avatar, tmp_path, unit, order):
    poses = random_poses(avatar, 25, seed=7)
    _, motion = write_and_read(avatar, poses, tmp_path, unit=unit, rotation_order=order)
    assert all(j.rotation_order == order for j in motion.joints)
    bodies = [EXPECTED_JOINTS[name][0] for name in motion.names]
    expected_pos, expected_rot = mujoco_bodies(avatar, poses, bodies)
    positions, rotations = motion.forward_kinematics()
    np.testing.assert_allclose(to_mjcf_m(positions, unit), expected_pos, rtol=0, atol=FK_TOL_M)
    # joint frames: BVH world rotation = C R_mujoco C^T (the avatar's body frames are world-aligned at rest)
    c = np.array([[1.0, 0, 0], [0, 0, 1.0], [0, -1.0, 0]])
    np.testing.assert_allclose(rotations, c @ expected_rot @ c.T, rtol=0, atol=ROTATION_TOL * 10)
    # End Sites move rigidly with their bodies
    _, rest_rot = mujoco_bodies(avatar, avatar.rest_qpos[None], bodies)
    tips = motion.end_site_positions()
    assert set(tips) == {"skullbase", "r_wrist", "l_wrist"}
    for name, tip in tips.items():
        i = motion.names.index(name)
        local = rest_rot[0, i].T @ to_mjcf_m(motion.joint(name).end_site, unit)
        expected_tip = expected_pos[:, i] + expected_rot[:, i] @ local
        np.testing.assert_allclose(to_mjcf_m(tip, unit), expected_tip, rtol=0, atol=FK_TOL_M)


def test_rest_pose_is_all_zero_rotations(avatar, tmp_path):
    _, motion = write_and_read(avatar, avatar.rest_qpos[None], tmp_path)
    np.testing.assert_array_equal(motion.frames[0, 3:], 0.0)


# -- joint angles against BAPs ------------------------------------------------------------------


@pytest.mark.parametrize(
    ("joint", "angle_deg"),
    [
        ("r_elbow_flexion", 60.0),
        ("l_elbow_twisting", -50.0),
        ("r_shoulder_abduct", -75.0),
        ("l_shoulder_flexion", 150.0),
        ("r_wrist_flexion", 40.0),
        ("l_wrist_flexion", 40.0),
        ("r_sternoclavicular_abduct", -25.0),
        ("vt6_roll", 12.0),
        ("skullbase_torsion", -30.0),
    ],
)
def test_single_joint_rotation_is_the_bap_about_the_bvh_axis(avatar, tmp_path, joint, angle_deg):
    q = single_joint_pose(avatar, joint, angle_deg)
    spec = avatar.joint(joint)
    bap_rad = FbaMap(avatar).pose_to_baps(q)[spec.bap - 1] * 1e-5
    _, motion = write_and_read(avatar, q[None], tmp_path)
    model = avatar.model
    jnt = model.joint(joint)
    body = model.body(jnt.bodyid[0]).name
    name = next(n for n, (b, _) in EXPECTED_JOINTS.items() if b == body)
    _, local = motion.local_transforms()
    expected = axis_angle(mjcf_axis_to_bvh(jnt.axis), bap_rad)
    np.testing.assert_allclose(local[0, motion.names.index(name)], expected, atol=math.radians(BAP_TOL_DEG))
    for i, other in enumerate(motion.names):  # every other joint stays at rest
        if other != name:
            np.testing.assert_allclose(local[0, i], np.eye(3), atol=ROTATION_TOL)


def test_spine_and_head_channels_are_the_baps(avatar, tmp_path):
    """XYZ is the spine's kinematic order (tilt, torsion, roll): each channel is one BAP."""
    poses = random_poses(avatar, 10, seed=3)
    _, motion = write_and_read(avatar, poses, tmp_path)
    baps = np.array([FbaMap(avatar).pose_to_baps(q) for q in poses])
    for vertebra in ("vl3", "vt6", "vc4", "skullbase"):
        channels = motion.channel_values(vertebra)
        for column, dof in enumerate(("tilt", "torsion", "roll")):
            bap = avatar.joint(f"{vertebra}_{dof}").bap
            np.testing.assert_allclose(
                channels[:, column], np.degrees(baps[:, bap - 1] * 1e-5), atol=BAP_TOL_DEG
            )


# -- Euler continuity -----------------------------------------------------------------------------


SWEEPS = [
    ("skullbase_torsion", None),
    ("r_shoulder_flexion", None),
    ("r_shoulder_abduct", None),
    ("r_shoulder_twisting", None),
    ("l_shoulder_flexion", None),
    ("l_shoulder_abduct", None),
    ("l_shoulder_twisting", None),
    ("r_shoulder_flexion", {"r_shoulder_abduct": -40.0, "r_shoulder_twisting": 60.0}),
    ("l_shoulder_abduct", {"l_shoulder_flexion": 90.0, "l_shoulder_twisting": -45.0}),
    ("r_elbow_twisting", {"r_elbow_flexion": 30.0}),  # ends on XYZ's singularity (Y = 90 deg)
    ("l_elbow_twisting", {"l_elbow_flexion": 30.0}),  # starts on it (Y = -90 deg)
]


@pytest.mark.parametrize(("joint", "base"), SWEEPS, ids=lambda v: str(v) if isinstance(v, str) else "")
def test_channels_are_continuous_over_slow_sweeps(avatar, tmp_path, joint, base):
    poses = sweep(avatar, joint, base=base)
    _, motion = write_and_read(avatar, poses, tmp_path)
    steps = np.abs(np.diff(motion.frames, axis=0))
    worst = np.unravel_index(np.argmax(steps), steps.shape)
    assert steps.max() < MAX_STEP_DEG, f"channel {worst[1]} jumps {steps.max():.1f} deg at frame {worst[0]}"
    expected, _ = mujoco_bodies(avatar, poses, [EXPECTED_JOINTS[n][0] for n in motion.names])
    positions, _ = motion.forward_kinematics()
    np.testing.assert_allclose(to_mjcf_m(positions, "cm"), expected, rtol=0, atol=FK_TOL_M)


@pytest.mark.parametrize("joint", ["r_shoulder_flexion", "l_shoulder_flexion", "r_shoulder_abduct"])
def test_zxy_order_is_continuous_through_its_singularity(avatar, tmp_path, joint):
    """ZXY locks at 90 deg of shoulder flexion; a pure sweep through it stays continuous."""
    poses = sweep(avatar, joint)
    _, motion = write_and_read(avatar, poses, tmp_path, rotation_order="ZXY")
    assert np.abs(np.diff(motion.frames, axis=0)).max() < MAX_STEP_DEG


def test_a_full_turn_unwraps_past_180_degrees():
    angles = np.radians(np.linspace(0.0, 400.0, 81))
    rotations = axis_rotation(2, angles)  # about Z, the last axis of XYZ
    euler = euler_angles_deg(rotations, "XYZ")
    np.testing.assert_allclose(euler[:, 2], np.degrees(angles), atol=1e-9)
    np.testing.assert_allclose(euler[:, :2], 0.0, atol=1e-9)


@pytest.mark.parametrize("order", ROTATION_ORDERS)
def test_euler_at_the_gimbal_singularity_holds_the_first_angle(order):
    i, j, k = ("XYZ".index(a) for a in order)
    first = np.radians(np.linspace(10.0, 20.0, 11))
    last = np.radians(np.linspace(0.0, 50.0, 11))
    rotations = axis_rotation(i, first) @ axis_rotation(j, np.full(11, math.pi / 2)) @ axis_rotation(k, last)
    rotations[0] = axis_rotation(i, first[:1])[0] @ axis_rotation(j, np.radians([80.0]))[0]  # regular
    euler = np.radians(euler_angles_deg(rotations, order))
    rebuilt = axis_rotation(i, euler[:, 0]) @ axis_rotation(j, euler[:, 1]) @ axis_rotation(k, euler[:, 2])
    np.testing.assert_allclose(rebuilt, rotations, atol=1e-12)
    np.testing.assert_allclose(euler[1:, 0], first[0], atol=1e-12)  # held from the regular frame
    np.testing.assert_allclose(euler[:, 1], [math.radians(80.0)] + [math.pi / 2] * 10, atol=1e-12)


# -- the real BVH files --------------------------------------------------------------------------

# name -> (joints, frames, root, rotation orders, head joint, head height in frame 0 [file unit])
REAL_FILES = {
    "SL_Avatar_Tpose.bvh": (19, 1, "hip", {"XYZ", "XZY", "YZX", "ZYX"}, "head", 69.0),
    "cmu_walk.bvh": (43, 344, "hip", {"ZXY", "ZYX"}, "head", 147.0),
    "dataset-1_bye_normal_001.bvh": (22, 111, "joint_Root", {"ZXY"}, "Head", 141.0),
    "dataset-1_call_normal_001.bvh": (22, 171, "joint_Root", {"ZXY"}, "Head", 141.0),
    "dataset-1_guide_normal_001.bvh": (22, 86, "joint_Root", {"ZXY"}, "Head", 140.0),
    "dataset-2_wave-both-hands_normal_008.bvh": (22, 178, "joint_Root", {"ZXY"}, "Head", 140.0),
    "dataset-2_wave-right-hand_normal_015.bvh": (22, 169, "joint_Root", {"ZXY"}, "Head", 140.0),
    "test_freebvh.bvh": (55, 69, "mixamorig:Hips", {"ZYX"}, "mixamorig:Head", 158.0),
    "test_mocapbank.bvh": (19, 455, "Hips", {"ZXY"}, "Head", 146.0),
}
HEAD_HEIGHT_TOL = 2.0  # [file unit], against the heights above (read off once; they are plausible)


@pytest.mark.shared
@pytest.mark.parametrize("name", sorted(REAL_FILES))
def test_real_bvh_files_parse(shared_data, name):
    n_joints, n_frames, root, orders, head, head_height = REAL_FILES[name]
    motion = read_bvh(shared_data / "bvh" / name)
    assert len(motion.joints) == n_joints
    assert motion.n_frames == n_frames
    assert motion.frames.shape == (n_frames, sum(len(j.channels) for j in motion.joints))
    assert motion.joints[0].name == root and motion.joints[0].parent is None
    assert {j.rotation_order for j in motion.joints} == orders
    if name.startswith("dataset-"):  # Bandai Namco: 6 channels on every joint
        assert all(len(j.channels) == 6 for j in motion.joints)
    if name == "test_freebvh.bvh":
        assert all(n.startswith("mixamorig:") for n in motion.names)
    assert 0.0 < motion.frame_time < 0.05
    # the person stands upright in frame 0 with the head at a human height (Bandai's position
    # channels replace the OFFSETs: added to them, its skeleton would be twice as tall)
    positions, _ = motion.forward_kinematics()
    assert np.all(np.isfinite(positions))
    head_y = positions[0, motion.names.index(head), 1]
    assert head_y > positions[0, 1:, 1].mean()
    assert head_y == pytest.approx(head_height, abs=HEAD_HEIGHT_TOL)


# -- malformed files ------------------------------------------------------------------------------

GOOD = """HIERARCHY
ROOT Hips
{
  OFFSET 0 0 0
  CHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation Yrotation
  JOINT Chest
  {
    OFFSET 0 10 0
    CHANNELS 3 Zrotation Xrotation Yrotation
    End Site
    {
      OFFSET 0 5 0
    }
  }
}
MOTION
Frames: 2
Frame Time: 0.04
0 90 0 0 0 0 0 0 0
0 90 0 10 20 30 1 2 3
"""

MALFORMED = [  # (what to replace, with what, line, message)
    ("OFFSET 0 10 0", "OFFSET 0 ten 0", 8, "OFFSET of Chest: not a number"),
    ("OFFSET 0 10 0", "OFFSET 0 10", 8, "expected 'OFFSET x y z' for Chest"),
    ("CHANNELS 3 Zrotation", "CHANNELS 3 Wrotation", 9, "unknown channel 'Wrotation' of Chest"),
    ("CHANNELS 3 Zrotation Xrotation Yrotation", "CHANNELS 4 Zrotation Xrotation Yrotation", 9, "says 4"),
    ("0 90 0 10 20 30 1 2 3", "0 90 0 10 20 30 1 2", 20, "frame 1 has 8 values; the hierarchy has 9"),
    ("0 90 0 10 20 30 1 2 3", "0 90 0 10 20 30 1 2 x", 20, "frame 1: not a number"),
    ("Frames: 2", "Frames: 3", 20, "the file ends where frame 2 of 3"),
    ("Frames: 2", "Frames: two", 17, "expected 'Frames: n'"),
    ("Frame Time: 0.04", "Frame Time: 0", 18, "Frame Time must be > 0"),
    ("  JOINT Chest\n", "  BONE Chest\n", 6, "expected JOINT, End Site or '}' in joint Hips"),
    ("}\nMOTION", "MOTION", 15, "expected JOINT, End Site or '}' in joint Hips, found 'MOTION'"),
    ("HIERARCHY", "HIERARCHIE", 1, "expected 'HIERARCHY'"),
    # str.isdigit() takes '²' but int() refuses it (ValueError before)
    ("Frames: 2", "Frames: \u00b2", 17, "expected 'Frames: n' \\(n: up to 18 digits 0-9\\)"),
    ("CHANNELS 3 Zrotation", "CHANNELS \u00b3 Zrotation", 9, "expected 'CHANNELS n name...' for Chest"),
    ("Frames: 2", "Frames: " + "9" * 5000, 17, "expected 'Frames: n'"),
    (
        "0 90 0 10 20 30 1 2 3",
        "0 90 0 10 20 30 1 2 1e400",
        20,
        "frame 1: values must be finite, found '1e400'",
    ),
    ("0 90 0 10 20 30 1 2 3", "0 90 0 10 20 30 1 2 \u0663", 20, "frame 1: not a number: '\u0663'"),
]


@pytest.mark.parametrize(("old", "new", "line", "message"), MALFORMED, ids=[m[3][:30] for m in MALFORMED])
def test_malformed_bvh_gives_the_line_and_the_problem(tmp_path, old, new, line, message):
    assert old in GOOD
    path = tmp_path / "bad.bvh"
    path.write_text(GOOD.replace(old, new, 1))
    with pytest.raises(BvhFormatError, match=f"bad.bvh:{line}: .*{message}") as info:
        read_bvh(path)
    assert info.value.line == line
    assert isinstance(info.value, RetargetError)


READ_TIME_LIMIT_S = 5.0  # [s] a pathological input must be read or refused within this


def test_a_huge_frame_count_is_an_error_at_the_end_of_the_file_not_a_memory_error(tmp_path):
    path = tmp_path / "huge.bvh"
    path.write_text(GOOD.replace("Frames: 2", "Frames: 100000000000"))
    with pytest.raises(BvhFormatError, match=r"huge.bvh:20: the file ends where frame 2 of 100000000000"):
        read_bvh(path)


@pytest.mark.parametrize("depth", [1_200, 20_000])
def test_deeply_nested_joints_read_without_recursion(depth):
    chain = "".join(f"JOINT j{k}\n{{\nOFFSET 0 1 0\nCHANNELS 1 Zrotation\n" for k in range(depth))
    hierarchy = GOOD.split("MOTION")[0].replace(
        "  JOINT Chest\n", chain + "}\n" * depth + "  JOINT Chest\n", 1
    )
    frame = " ".join(["0"] * (9 + depth))  # the root at the origin, every joint at rest
    start = time.perf_counter()
    motion = parse_bvh(f"{hierarchy}MOTION\nFrames: 1\nFrame Time: 0.04\n{frame}\n")
    assert time.perf_counter() - start < READ_TIME_LIMIT_S
    assert len(motion.joints) == depth + 2
    assert [j.parent for j in motion.joints[1:-1]] == list(range(depth))  # each j inside the one before
    assert motion.joint("Chest").parent == 0
    positions, _ = motion.forward_kinematics()
    assert positions[0, depth, 1] == pytest.approx(depth)  # the innermost j, OFFSET 0 1 0 per level


def test_good_sample_parses_with_crlf_and_tabs():
    motion = parse_bvh(GOOD.replace("\n", "\r\n").replace("  ", "\t"))
    assert motion.names == ("Hips", "Chest")
    np.testing.assert_allclose(motion.channel_values("Chest")[1], [1, 2, 3])
    np.testing.assert_allclose(motion.joint("Chest").end_site, [0, 5, 0])


def test_missing_and_empty_files(tmp_path):
    with pytest.raises(BvhFormatError, match="cannot read the file"):
        read_bvh(tmp_path / "absent.bvh")
    (tmp_path / "empty.bvh").write_text("\n\n")
    with pytest.raises(BvhFormatError, match="empty.bvh: the file is empty"):
        read_bvh(tmp_path / "empty.bvh")


# -- writing: inputs and atomicity ----------------------------------------------------------------


def test_bad_inputs_raise_clear_errors(avatar, tmp_path):
    path = tmp_path / "motion.bvh"
    q = avatar.rest_qpos
    with pytest.raises(BvhError, match=rf"\(n_frames >= 1, {avatar.model.nq}\) qpos array, got shape \(3,\)"):
        write_bvh(avatar, q[:3], path, fps=FPS)
    bad = q.copy()
    bad[5] = np.nan
    with pytest.raises(BvhError, match=r"frame 0, qpos\[5\] is nan"):
        write_bvh(avatar, bad[None], path, fps=FPS)
    with pytest.raises(BvhError, match="fps must be a finite frame rate > 0"):
        write_bvh(avatar, q[None], path, fps=0.0)
    with pytest.raises(BvhError, match=r"unknown BVH unit 'mm'; units: \['cm', 'm'\]"):
        write_bvh(avatar, q[None], path, fps=FPS, unit="mm")
    with pytest.raises(BvhError, match="unknown rotation order 'XYX'"):
        write_bvh(avatar, q[None], path, fps=FPS, rotation_order="XYX")
    assert not list(tmp_path.iterdir())


def test_write_replaces_atomically(avatar, tmp_path):
    path = tmp_path / "motion.bvh"
    path.write_text("old")
    write_bvh(avatar, random_poses(avatar, 3, seed=0), path, fps=FPS)
    assert read_bvh(path).n_frames == 3
    assert [p.name for p in tmp_path.iterdir()] == ["motion.bvh"]  # no temporary file left


# -- Blender ----------------------------------------------------------------------------------------


@needs_blender
def test_blender_imports_the_hierarchy_and_the_motion(avatar, tmp_path):
    """Blender's default axes (BVH (X, Y, Z) -> Blender (X, -Z, Y)) put our file in MuJoCo's world."""
    n = 12
    t = np.linspace(0.0, 1.0, n)[:, None]
    poses = (1 - t) * avatar.keyframe("ready") + t * random_poses(avatar, 1, seed=11)
    path = write_bvh(avatar, poses, tmp_path / "wave.bvh", fps=FPS)
    out = tmp_path / "blender.json"
    frames = [0, 5, n - 1]
    dump = blender_import(path, out, frames)
    assert [(b["name"], b["parent"]) for b in dump["bones"]] == [
        (k, v[1]) for k, v in EXPECTED_JOINTS.items()
    ]
    assert dump["fps"] == pytest.approx(FPS)
    bodies = [v[0] for v in EXPECTED_JOINTS.values()]
    expected, rotations = mujoco_bodies(avatar, poses[frames], bodies)
    skeleton = bvh_skeleton(avatar, unit="m")
    rest_rot = mujoco_bodies(avatar, avatar.rest_qpos[None], bodies)[1][0]
    for f, frame in enumerate(dump["frames"]):
        heads = np.array([frame["heads"][name] for name in EXPECTED_JOINTS])
        np.testing.assert_allclose(heads, expected[f], rtol=0, atol=BLENDER_TOL_M)
        for i, joint in enumerate(skeleton.joints):  # leaf bones end at the End Sites
            if joint.end_site is not None:
                local = rest_rot[i].T @ to_mjcf_m(joint.end_site, "m")
                tip = expected[f, i] + rotations[f, i] @ local
                np.testing.assert_allclose(frame["tails"][joint.name], tip, rtol=0, atol=BLENDER_TOL_M)
