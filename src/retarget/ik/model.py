"""The IK model: the avatar's arms alone, every other joint welded at rest.

IK drives only the arm joints (shoulder, elbow, wrist per side). Solving on a model with the spine,
neck and face joints removed keeps the QP at 14 variables instead of 47: mink's cost grows with
``nv``. The head and torso stay at rest in this model, so collision avoidance sees the rest head.
"""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np
import numpy.typing as npt

from retarget.avatar import HAND_POINT_SITES, Avatar
from retarget.exceptions import IKError

#: Joints IK moves, per side, in kinematic order (shoulder to wrist).
ARM_DOFS = (
    "shoulder_flexion",
    "shoulder_abduct",
    "shoulder_twisting",
    "elbow_flexion",
    "elbow_twisting",
    "wrist_flexion",
    "wrist_pivot",
)
#: Geoms that must not pass through the body, per side.
ARM_GEOMS = ("forearm", "palm", "fingers")
#: Geoms of the body the arms must stay out of.
BODY_GEOMS = ("chest", "abdomen", "pelvis", "head", "lower_face", "neck")


@dataclass(frozen=True)
class ArmModel:
    """The reduced model and its index maps to and from the full avatar.

    Attributes:
        model: compiled MuJoCo model with only the arm joints.
        joint_names: its joints, in its qpos order.
        full_qpos_index: (nq_ik,) index into the full avatar's qpos for each IK joint.
        side_dofs: per side, the IK dof indices of that arm.
        shoulder_body: per side, the body whose origin is the shoulder joint centre.
    """

    model: mujoco.MjModel
    joint_names: tuple[str, ...]
    full_qpos_index: npt.NDArray[np.intp]
    side_dofs: dict[str, npt.NDArray[np.intp]]
    shoulder_body: dict[str, str]

    def to_full(self, q_ik: npt.ArrayLike, q_full: npt.ArrayLike) -> npt.NDArray[np.float64]:
        """A copy of ``q_full`` with the arm joints set from ``q_ik``."""
        out = np.array(q_full, dtype=np.float64)
        out[self.full_qpos_index] = q_ik
        return out

    def from_full(self, q_full: npt.ArrayLike) -> npt.NDArray[np.float64]:
        """The arm joints of a full-avatar qpos."""
        return np.asarray(q_full, dtype=np.float64)[self.full_qpos_index].copy()


def build_arm_model(avatar: Avatar, xml_path: str | None = None) -> ArmModel:
    """Compile the arms-only IK model from the avatar's MJCF.

    Args:
        avatar: the loaded avatar (its joint map gives the full-model indices).
        xml_path: the MJCF to reduce; default: the shipped ``avatar.xml``.
    """
    from retarget.avatar_builder import build_avatar_xml
    from retarget.resources import avatar_model_dir

    if xml_path is None and avatar.height_m == _default_height():
        spec = mujoco.MjSpec.from_file(str(avatar_model_dir() / "avatar.xml"))
    elif xml_path is None:
        spec = mujoco.MjSpec.from_string(build_avatar_xml(avatar.height_m))
    else:
        spec = mujoco.MjSpec.from_file(xml_path)
    keep = {f"{s}_{dof}" for s in ("r", "l") for dof in ARM_DOFS}
    missing = sorted(keep - {j.name for j in avatar.joints})
    if missing:
        raise IKError(f"the avatar lacks arm joints IK needs: {missing} (avatar.toml)")
    for joint in list(spec.joints):
        if joint.name not in keep:
            spec.delete(joint)
    for key in list(spec.keys):
        spec.delete(key)
    try:
        model = spec.compile()
    except ValueError as err:
        raise IKError(f"cannot compile the IK arm model: {err}") from err
    names = tuple(model.joint(i).name for i in range(model.njnt))
    full_index = np.array([avatar.joint(n).qpos_index for n in names], dtype=np.intp)
    side_dofs = {
        side: np.array([model.joint(f"{prefix}_{dof}").dofadr[0] for dof in ARM_DOFS], dtype=np.intp)
        for side, prefix in (("right", "r"), ("left", "l"))
    }
    for site in HAND_POINT_SITES.values():
        if mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SITE, site) < 0:
            raise IKError(f"the avatar has no hand site {site!r} (avatar.xml)")
    return ArmModel(
        model=model,
        joint_names=names,
        full_qpos_index=full_index,
        side_dofs=side_dofs,
        shoulder_body={"right": "r_upperarm", "left": "l_upperarm"},
    )


def _default_height() -> float:
    from retarget.resources import avatar_model_dir, load_toml

    return float(load_toml(avatar_model_dir() / "avatar.toml")["body"]["height_m"])
