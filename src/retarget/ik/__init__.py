"""Hand-position inverse kinematics on the avatar's arms (mink on MuJoCo)."""

from retarget.ik.model import ARM_DOFS, ArmModel, build_arm_model
from retarget.ik.solver import HandIK, HandResult, HandStatus, IKResult, IKSettings

__all__ = [
    "ARM_DOFS",
    "ArmModel",
    "HandIK",
    "HandResult",
    "HandStatus",
    "IKResult",
    "IKSettings",
    "build_arm_model",
]
