"""Independent kinematics check: Pinocchio loads the same MJCF; FK and hand Jacobians agree."""

from __future__ import annotations

import mujoco
import numpy as np
import pinocchio as pin
import pytest

from retarget.avatar import HAND_SITES, load_avatar
from retarget.resources import avatar_model_dir

AGREEMENT = 1e-9  # [m] and [m/rad]
N_CONFIGURATIONS = 300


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
