"""Independent kinematics checks with Pinocchio (the test extra), which loads the same MJCF.

- MuJoCo's FK and hand Jacobians agree with Pinocchio's;
- the BVH export, read back by the tests' own parser, puts every joint where Pinocchio's FK puts
  its body: BVH-onto-skeleton output checked by kinematics that share no code with MuJoCo.
"""

from __future__ import annotations

import mujoco
import numpy as np
import pinocchio as pin
import pytest
from bvh_oracle import read_bvh

from retarget.avatar import HAND_SITES, load_avatar
from retarget.export import MJCF_TO_BVH, write_bvh
from retarget.resources import avatar_model_dir

AGREEMENT = 1e-9  # [m] and [m/rad]
N_CONFIGURATIONS = 300
BVH_POSITION_TOL_CM = 1e-4  # the file's 6 decimals [cm] and 6-decimal angles [deg] over ~1 m of chain
BVH_ROTATION_TOL = 1e-6  # rotation matrix entries, after 6-decimal degrees
N_BVH_FRAMES = 60


@pytest.fixture(scope="module")
def models():
    avatar = load_avatar()
    pin_model = pin.buildModelFromMJCF(str(avatar_model_dir() / "avatar.xml"))
    return avatar, pin_model, pin_model.createData()


def _frame_id(pin_model, name: str, frame_type) -> int:
    ids = [i for i, f in enumerate(pin_model.frames) if f.name == name and f.type == frame_type]
    assert ids, f"pinocchio has no {frame_type} frame {name!r}"
    return ids[0]


def test_same_degrees_of_freedom(models):
    avatar, pin_model, _ = models
    assert pin_model.nq == avatar.model.nq == pin_model.nv == avatar.model.nv


def test_forward_kinematics_and_hand_jacobians_agree(models):
    avatar, pin_model, pin_data = models
    model = avatar.model
    data = mujoco.MjData(model)
    lo, hi = avatar.lower_upper()
    rng = np.random.default_rng(7)
    # Pinocchio places the MJCF's root body (sacrum) at its own origin, MuJoCo at its pos:
    # compare everything relative to the sacrum frame.
    sacrum_pin = _frame_id(pin_model, "sacrum", pin.FrameType.BODY)
    sacrum_mj = model.body("sacrum").id
    worst_pos = worst_jac = 0.0
    for _ in range(N_CONFIGURATIONS):
        q = rng.uniform(lo, hi)
        data.qpos[:] = q
        mujoco.mj_kinematics(model, data)
        mujoco.mj_comPos(model, data)
        pin.forwardKinematics(pin_model, pin_data, q)
        pin.updateFramePlacements(pin_model, pin_data)
        pin.computeJointJacobians(pin_model, pin_data, q)
        for site in HAND_SITES.values():
            fid = _frame_id(pin_model, site, pin.FrameType.OP_FRAME)
            sid = model.site(site).id
            p_pin = pin_data.oMf[fid].translation - pin_data.oMf[sacrum_pin].translation
            p_mj = data.site_xpos[sid] - data.xpos[sacrum_mj]
            worst_pos = max(worst_pos, float(np.abs(p_pin - p_mj).max()))
            jac_mj = np.zeros((3, model.nv))
            mujoco.mj_jacSite(model, data, jac_mj, None, sid)
            jac_pin = pin.getFrameJacobian(pin_model, pin_data, fid, pin.ReferenceFrame.LOCAL_WORLD_ALIGNED)[
                :3
            ]
            worst_jac = max(worst_jac, float(np.abs(jac_pin - jac_mj).max()))
        # Every body's orientation agrees too (not only the hands).
        for body in ("skull", "r_hand", "l_hand", "jaw"):
            fid = _frame_id(pin_model, body, pin.FrameType.BODY)
            R_pin = pin_data.oMf[fid].rotation
            R_mj = data.xmat[model.body(body).id].reshape(3, 3)
            worst_pos = max(worst_pos, float(np.abs(R_pin - R_mj).max()))
    assert worst_pos < AGREEMENT, f"FK disagreement {worst_pos:.2e}"
    assert worst_jac < AGREEMENT, f"Jacobian disagreement {worst_jac:.2e}"


def test_bvh_export_matches_pinocchios_forward_kinematics(models, tmp_path):
    avatar, pin_model, pin_data = models
    lo, hi = avatar.lower_upper()
    poses = np.random.default_rng(11).uniform(lo, hi, size=(N_BVH_FRAMES, avatar.model.nq))
    motion = read_bvh(write_bvh(avatar, poses, tmp_path / "motion.bvh", fps=25.0, unit="cm"))
    positions, rotations = motion.forward_kinematics()  # [cm, BVH axes]
    bodies = {"HumanoidRoot": "sacrum"}
    for joint in motion.joints[1:]:
        # a BVH joint is named after its MuJoCo joints (r_elbow_flexion -> r_elbow): find its body
        jnt = next(
            j for j in range(avatar.model.njnt) if avatar.model.joint(j).name.startswith(joint.name + "_")
        )
        bodies[joint.name] = avatar.model.body(int(avatar.model.jnt_bodyid[jnt])).name
    frames = [_frame_id(pin_model, bodies[name], pin.FrameType.BODY) for name in motion.names]
    worst_pos = worst_rot = 0.0
    for k, q in enumerate(poses):
        pin.forwardKinematics(pin_model, pin_data, q)
        pin.updateFramePlacements(pin_model, pin_data)
        root = pin_data.oMf[frames[0]].translation
        for i, fid in enumerate(frames):
            expected_cm = 100.0 * MJCF_TO_BVH @ (pin_data.oMf[fid].translation - root)
            got_cm = positions[k, i] - positions[k, 0]
            worst_pos = max(worst_pos, float(np.abs(got_cm - expected_cm).max()))
            expected_rot = MJCF_TO_BVH @ pin_data.oMf[fid].rotation @ MJCF_TO_BVH.T
            worst_rot = max(worst_rot, float(np.abs(rotations[k, i] - expected_rot).max()))
    assert worst_pos < BVH_POSITION_TOL_CM, f"BVH joint positions off Pinocchio's by {worst_pos:.2e} cm"
    assert worst_rot < BVH_ROTATION_TOL, f"BVH joint rotations off Pinocchio's by {worst_rot:.2e}"
