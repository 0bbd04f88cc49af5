"""VMC bone rotations against an independent computation with rotation matrices (scipy)."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from retarget.avatar import load_avatar
from retarget.net.vmc import BONE_MAP, VmcPoser, quat_mujoco_to_unity

ROTATION_TOL = 1e-12  # matrix entries
N_POSES = 40

# MJCF (x left, y back, z up) -> Unity (X right, Y up, Z forward), spelt out here: det = -1.
M = np.array([[-1.0, 0.0, 0.0], [0.0, 0.0, 1.0], [0.0, -1.0, 0.0]])
ARMS_DOWN = {  # Unity-frame rotation from the T-pose to the avatar's rest, arms hanging
    **dict.fromkeys(("LeftUpperArm", "LeftLowerArm", "LeftHand"), Rotation.from_euler("z", 90, degrees=True)),
    **dict.fromkeys(
        ("RightUpperArm", "RightLowerArm", "RightHand"), Rotation.from_euler("z", -90, degrees=True)
    ),
}


@pytest.fixture(scope="module")
def avatar():
    return load_avatar()


def expected_local_rotations(avatar, q, *, tpose):
    """Per bone: M (R_parent^T R_body) M^T, between the T-pose offsets of parent and bone."""
    model = avatar.model
    data = mujoco.MjData(model)
    data.qpos[:] = q
    mujoco.mj_kinematics(model, data)
    out = {}
    for body, bone in BONE_MAP.items():
        body_id = model.body(body).id
        parent_id = int(model.body_parentid[body_id])
        local = data.xmat[parent_id].reshape(3, 3).T @ data.xmat[body_id].reshape(3, 3)
        unity = M @ local @ M.T
        if tpose:
            identity = Rotation.identity()
            parent = ARMS_DOWN.get(BONE_MAP.get(model.body(parent_id).name, ""), identity)
            unity = parent.inv().as_matrix() @ unity @ ARMS_DOWN.get(bone, identity).as_matrix()
        out[bone] = unity
    return out


@pytest.mark.parametrize("tpose", [True, False])
def test_bone_rotations_are_the_body_rotations_in_unitys_frame(avatar, tpose):
    poser = VmcPoser(avatar, tpose=tpose)
    lo, hi = avatar.lower_upper()
    rng = np.random.default_rng(3)
    worst = 0.0
    for q in [avatar.rest_qpos, *rng.uniform(lo, hi, size=(N_POSES, avatar.model.nq))]:
        expected = expected_local_rotations(avatar, q, tpose=tpose)
        for bone in poser.bones(q):
            got = Rotation.from_quat(bone.rotation_xyzw).as_matrix()  # scipy's order is x, y, z, w
            worst = max(worst, float(np.abs(got - expected[bone.name]).max()))
    assert worst < ROTATION_TOL


def test_quaternion_conversion_matches_the_matrix_map():
    rng = np.random.default_rng(5)
    for quat_wxyz in rng.normal(size=(50, 4)):
        quat_wxyz /= np.linalg.norm(quat_wxyz)
        matrix = np.empty(9)
        mujoco.mju_quat2Mat(matrix, quat_wxyz)
        unity = Rotation.from_quat(quat_mujoco_to_unity(quat_wxyz)).as_matrix()
        np.testing.assert_allclose(unity, M @ matrix.reshape(3, 3) @ M.T, atol=ROTATION_TOL)
